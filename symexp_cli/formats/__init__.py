"""File formats that a ROS node can load with numpy alone (README, "File formats").

Every module here imports numpy and the standard library only (and, where a format builds on another, the
sibling module), so a user copies the file into a node: ``controller_file`` (reach controllers,
``symexp-controller/2``), ``plan_file`` (reservation joint controllers, ``symexp-joint/2``), ``joint_file``
(the paper's composition, ``symexp-joint/1``) and ``coupled_groups`` (which robots a joint file solves
together): the keys, the validation and the lookups. Errors are ``ValueError`` naming the file and the key.
The writers live with what they write: ``symbolic.controller_files.controller_arrays``,
``reservations.tubes.plans_to_arrays``, ``joint_file.joint_arrays`` (which takes the version).

May import: numpy, the standard library and each other; nothing else of symexp."""
