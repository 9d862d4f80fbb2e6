"""The EdRo educational arm (Section V-B): ``spec`` registers ``plant.type: edro``, ``sim`` is
its MuJoCo model and kinematics, ``teacher`` the kinesthetic demonstrator of its paths,
``metrics`` and ``plots`` judge and show the end effector's path."""
