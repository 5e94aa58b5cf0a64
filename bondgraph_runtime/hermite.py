"""The dense output of a one-step method that knows f at both ends of its step: the cubic Hermite
interpolant, third order whatever the method's stages (numpy only)."""

import numpy
from scipy.integrate import DenseOutput


class HermiteStep(DenseOutput):
    """Cubic Hermite interpolation between (t_old, y_old, f_old) and (t, y_new, f_new).

    >>> step = HermiteStep(0.0, 2.0, numpy.array([0.0]), numpy.array([0.0]), numpy.array([4.0]),
    ...                    numpy.array([4.0]))
    >>> float(step(1.0)[0])  # y = t^2, which a cubic reproduces
    1.0
    """

    def __init__(self, t_old, t, y_old, f_old, y_new, f_new):
        super().__init__(t_old, t)
        self.hs = t - t_old
        self.y_old, self.y_new = y_old, y_new
        self.slope_old, self.slope_new = self.hs * f_old, self.hs * f_new

    def _call_impl(self, t):
        # y_old plus the increment (the weights of y_old and y_new add up to 1): a state that did not move
        # is returned to the last bit
        s = (numpy.asarray(t) - self.t_old) / self.hs
        s2, s3 = s * s, s * s * s
        c_f0, c_y1, c_f1 = s3 - 2 * s2 + s, 3 * s2 - 2 * s3, s3 - s2
        change = self.y_new - self.y_old
        if numpy.ndim(s) == 0:
            return self.y_old + (c_y1 * change + c_f0 * self.slope_old + c_f1 * self.slope_new)
        return self.y_old[:, None] + (numpy.outer(change, c_y1) + numpy.outer(self.slope_old, c_f0)
                                      + numpy.outer(self.slope_new, c_f1))
