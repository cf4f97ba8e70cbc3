"""ROS interop without a ROS install: bags in (``bags``), bags out (``messages``, ``markers``, ``export``) and the live
planner over rosbridge (``rosbridge``).

May import: ``sim``, ``formats``, ``maps``, ``robots`` and the root helpers (``rosbridge`` takes a planner
object; the planner table is ``experiments``'s)."""
