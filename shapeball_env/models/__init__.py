"""Physical models both simulators share (PyBullet's ``sim`` and the batched ``analytic``), and that
system identification and rendering replay: the skin between the actuators (``skin``) and the
actuators' response to a command (``actuators``). Pure numpy; nothing here calls a simulator."""
