# People for maps/arena_rooms/arena_rooms.yaml (5 m x 4 m, three rooms; see maps/arena_rooms/SOURCE.txt):
#   symexp simulate maps/arena_rooms/arena_rooms.yaml --team configs/teams/demo3.yaml --planner frontier \
#       --people configs/people/arena_rooms.yaml -o out/people
# P1 walks a loop in the south-east room and pauses 2 s at each corner; P2 wanders the north-east room.
# Form: README, "People". speed in m/s, radius in m (default 0.25), pause_s in s (default 0).
people:
  - {id: P1, radius: 0.25, speed: 0.5, path: [[2.5, 0.5], [3.3, 0.5], [3.3, 1.5], [2.5, 1.5]], pause_s: 2.0}
  - {id: P2, radius: 0.25, speed: 0.8, region: [2.4, 4.7, 2.4, 3.7]}
