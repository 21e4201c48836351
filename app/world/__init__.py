"""The simulated office as a process of its own, and the robots that drive in it from afar.

* :mod:`app.world.protocol` — the JSON messages between a world and its controllers and
  observers (pure encoding, no I/O);
* :mod:`app.world.server` — :class:`~app.world.server.WorldServer`, one office with all
  its robots, ticked for the controllers connected over WebSocket (``errand world``);
* :mod:`app.world.remote` — :class:`~app.world.remote.RemoteBody`, a
  :class:`~app.robot.body.RobotBody` whose office is a world process (``errand worker``
  with ``ERRAND_WORLD_URL``), and :class:`~app.world.remote.WorldObserver`, the read-only
  view an API process shows on its dashboard.
"""
