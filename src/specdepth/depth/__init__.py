"""Depth correction: wrong-depth removal (``cleanup``) and completion by global optimisation
(``complete``, energy in ``energy``, solver in ``multigrid``)."""
