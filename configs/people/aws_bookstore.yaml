# People for maps/aws_bookstore/map.yaml (the AWS RoboMaker bookstore, 19.2 m x 19.2 m; maps/aws_bookstore/SOURCE.txt):
#   symexp simulate maps/aws_bookstore/map.yaml --team configs/teams/paper3.yaml --starts auto \
#       --planner frontier --people configs/people/aws_bookstore.yaml -o out/bookstore_people
# A clerk walks the aisle y = 2 back and forth, pausing 3 s at each end; four customers wander the rooms.
# Form: README, "People". speed in m/s, radius in m (default 0.25), pause_s in s (default 0).
people:
  - {id: clerk, radius: 0.25, speed: 0.8, path: [[-3.5, 2.0], [1.5, 2.0]], pause_s: 3.0}
  - {id: C1, radius: 0.25, speed: 1.0, region: [-6.5, -1.0, 4.5, 6.5], pause_s: 1.0}
  - {id: C2, radius: 0.25, speed: 0.7, region: [-5.5, -2.5, -3.5, -2.0]}
  - {id: C3, radius: 0.3, speed: 1.0, region: [0.5, 4.0, -3.5, -2.5], pause_s: 2.0}
  - {id: C4, radius: 0.25, speed: 0.5, region: [4.5, 6.0, 0.5, 1.5]}
