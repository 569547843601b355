"""A pythonfmu 0.7.0 FMU that fails on purpose, for tests/cli_run_outcomes.rs:
its do_step raises at the first step that starts at or after `fail_at`
(default 0.05 s), so the master must end the run cleanly and report it.
Its output `t_out` is the time reached, so the recorded rows can be checked.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real, String
from pythonfmu.enums import Fmi2Status


class Failing(Fmi2Slave):
    description = "Fails on purpose in do_step at t >= fail_at"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fail_at = 0.05
        self.t_out = 0.0
        self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("t_out", causality=Fmi2Causality.output))
        # "raise": an exception in do_step; "false": do_step returns False.
        self.mode = "raise"
        self.register_variable(String("mode", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_at - 1e-12:
            if self.mode == "false":
                self.log(f"deliberate refusal at t = {current_time}", Fmi2Status.error)
                return False
            raise RuntimeError(f"deliberate failure at t = {current_time}")
        self.t_out = current_time + step_size
        return True
