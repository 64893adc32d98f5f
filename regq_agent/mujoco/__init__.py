"""Regularised DDPG for low-dimensional tasks (paper Sec. III-D): the algorithm (``ddpg``), its
hand-written update (``fastgrad``), env glue (``env``) and reference export (``export``)."""
