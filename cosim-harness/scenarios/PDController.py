"""A PD controller as a pythonfmu 0.7.0 FMI 2.0 Co-Simulation FMU.

It pushes node 5 of the rotor back towards the axis with
    F_y = -(kp * y + kd * vy),   F_x = -(kp * x + kd * vx)
and is coupled to RotorContact through F_ext_y / F_ext_x (the rotor's
external force, at node `ext_node` = 5). The outputs are computed in
do_step (and at the end of initialisation) from the inputs the master set
before the step: a sampled PD law. Which rotor state the force applied over
[t_k, t_k+1) comes from depends on the master algorithm: with Jacobi (as in
FMPy's container_fmu) it is the state at t_(k-1), one sample late; with
Gauss-Seidel and the rotor stepped first, the state at t_k.

Built by `rotorsim` (scenario `pd-controller`, file `builtin:PDController`) and by
the tests, with a Python that has pythonfmu 0.7.0 (the pinned venv):
    .venv/bin/python -m pythonfmu build -f PDController.py -d OUT
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PDController(Fmi2Slave):
    author = "rotor contact-force workspace developers"
    description = "PD controller on the lateral displacement of one rotor node"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # Gains: N/m and N s/m (default: chosen in cosim-harness/README.md).
        self.kp = 2.0e7
        self.kd = 2.0e5
        self.y = 0.0
        self.x = 0.0
        self.vy = 0.0
        self.vx = 0.0
        self.F_y = 0.0
        self.F_x = 0.0
        for name in ("kp", "kd"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
            )
        for name in ("y", "x", "vy", "vx"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("F_y", "F_x"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self._update()

    def _update(self):
        self.F_y = -(self.kp * self.y + self.kd * self.vy)
        self.F_x = -(self.kp * self.x + self.kd * self.vx)

    def do_step(self, current_time, step_size):
        self._update()
        return True
