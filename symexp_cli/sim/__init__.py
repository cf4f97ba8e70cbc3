"""The simulator: the true world, sensing, the safety monitor, the episode loop and its folder (paper
sections III and IV).

* ``interface``: what a planner sees and must provide (``WorldInfo``, the ``Planner`` protocol).
* ``world``: the robots on the true map with their true dynamics, disturbances and contacts.
* ``people``: the people file and the people's motion on the true map (issue 24).
* ``localization``: each robot's pose estimate within its localization bound (what the planner sees).
* ``sensing``: 2D lidar by ray casting and each robot's own map M_i, registered at the estimate.
* ``monitor``: the independent safety monitor (exact distances to the true obstacles).
* ``starts``: valid start configurations (Remark 3.14).
* ``metrics``: Explore-Bench metrics of an episode.
* ``time_breakdown``: where each robot's time goes (driving, turning, waiting, no plan, decision latency).
* ``episode``: the closed loop of one episode, its limits and signals.
* ``episode_files``: the episode folder (episode.json, trajectory.csv, events.jsonl, maps, picture).

May import: ``robots``, ``maps``, ``formats``, ``viz`` and the root helpers; never a planner, the planner
table or ``experiments``: ``run_episode`` takes a planner object."""
