"""The paper's DC-motor pendulum (Section V-A): ``spec`` registers ``plant.type: pendulum``,
``sim`` is its model, ``teacher`` the swing-up demonstrator (bang-bang energy pumping, then
LQR balance)."""
