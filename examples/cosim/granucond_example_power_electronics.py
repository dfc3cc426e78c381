"""A power-electronics FMU for the GranuCond co-simulation example (pythonfmu).

Two sources behind a series resistance R_series [Ohm] feed the bed's lid electrode:

* mode 0, a capacitor bank C [F] charged to V0 [V], discharging through the bed. The bed's port
  conductance G [S] (GranuCond's output Y_lid_lid, an input here) lets this FMU integrate the
  discharge implicitly: over a step h the bank voltage decays exactly,
  V_c(t + h) = V_c(t) exp(-h G' / C) with G' = G / (1 + R_series G); without G (0 or NaN) it falls
  back to the explicit charge balance V_c -= I h / C with the measured bed current I;
* mode 1, a PWM voltage source of amplitude V_pwm [V], frequency f_pwm [Hz] and duty cycle.

Output V [V] is the terminal voltage V = V_source / (1 + R_series G) that the bed sees (its
lid.voltage), evaluated for the G last set (set G before reading V). The module name is unique among pythonfmu FMUs (two FMUs whose scripts share a
module name cannot load in one process).
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status


class PowerElectronicsFMU(Fmi2Slave):
    author = "GranuCond example"
    description = "Capacitor bank (mode 0) or PWM voltage source (mode 1) behind a series resistance"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "PowerElectronics"
        self.mode = 0
        self.C = 500.0
        self.V0 = 0.2
        self.R_series = 2e-5
        self.V_pwm = 0.05
        self.f_pwm = 200.0
        self.duty = 0.3
        self.I = 0.0
        self.G = 0.0
        self.V_c = 0.0
        self.V_source = 0.0  # bank voltage (mode 0) or PWM level (mode 1) [V]
        self.E = 0.0
        self.charge = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Integer("mode", **par, description="0 capacitor bank, 1 PWM source"))
        for name, desc in (("C", "Capacitance of the bank [F]"),
                           ("V0", "Initial bank voltage [V]"),
                           ("R_series", "Series resistance [Ohm]"),
                           ("V_pwm", "PWM amplitude [V]"), ("f_pwm", "PWM frequency [Hz]"),
                           ("duty", "PWM duty cycle [1]")):
            self.register_variable(Real(name, **par, description=desc))
        inp = dict(causality=Fmi2Causality.input, variability=Fmi2Variability.continuous)
        self.register_variable(Real("I", **inp, description="Bed current (lid.current) [A]"))
        self.register_variable(Real("G", **inp, description="Bed port conductance "
                                                            "(Y_lid_lid) [S]"))
        out = dict(causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                   initial=Fmi2Initial.exact)
        self.register_variable(Real("V", **out, description="Terminal voltage (to lid.voltage) [V]",
                                    getter=lambda: self._terminal(self.V_source)))
        self.register_variable(Real("V_c", **out, description="Bank voltage [V]"))
        self.register_variable(Real("E", **out, description="Energy delivered to the bed [J]"))
        self.register_variable(Real("charge", **out, description="Charge delivered [C]"))

    def _terminal(self, v_source):
        g = self.G if (self.G == self.G and self.G > 0.0) else 0.0
        return v_source / (1.0 + self.R_series * g)

    def _pwm(self, t):
        return self.V_pwm if (t * self.f_pwm) % 1.0 < self.duty else 0.0

    def exit_initialization_mode(self):
        self.V_c = self.V0 if self.mode == 0 else 0.0
        self.V_source = self.V_c if self.mode == 0 else self._pwm(0.0)

    def do_step(self, current_time, step_size):
        try:
            h = step_size
            # what the bed drew over the step (it held V)
            self.E += self._terminal(self.V_source) * self.I * h
            self.charge += self.I * h
            if self.mode == 0:
                g = self.G if (self.G == self.G and self.G > 0.0) else 0.0
                if g > 0.0:
                    self.V_c *= math.exp(-h * g / (1.0 + self.R_series * g) / self.C)
                else:
                    self.V_c -= self.I * h / self.C
                self.V_source = self.V_c
            else:
                self.V_source = self._pwm(current_time + h)
            return True
        except Exception as e:  # noqa: BLE001 (an exception would kill the instance)
            self.log(f"PowerElectronics do_step: {e!r}".replace("%", "%%"), Fmi2Status.error)
            return False
