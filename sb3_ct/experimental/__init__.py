"""
Options that won only inside one benchmark's configuration, kept out of the algorithms' arguments: a full-matrix
Adam for critics of few parameters, and the inverse-variance weighted martingale loss (docs/experiment-log.md).
"""

from sb3_ct.experimental.optimizers import NaturalAdam
from sb3_ct.experimental.residual_weighting import (
    ResidualVarianceNetwork,
    ResidualWeightedCTDDPG,
    ResidualWeightedDAU,
    inverse_variance_weights,
    residual_variance_loss,
)

__all__ = [
    "NaturalAdam",
    "ResidualVarianceNetwork",
    "ResidualWeightedCTDDPG",
    "ResidualWeightedDAU",
    "inverse_variance_weights",
    "residual_variance_loss",
]
