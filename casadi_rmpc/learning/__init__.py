"""Learning: data -> sets (confidence supports of Ch. 7; disturbances consistent with data;
set-membership parameter sets of Ch. 6; the bounding box of samples with its scenario-approach
guarantee, Fig. 9.2's E_tr)."""

from .confidence import (
    FAMILIES,
    SymmetricUniform,
    TruncatedNormal,
    Uniform,
    author_support,
    confidence_support,
    convex_hull_support,
)
from .consistency import consistent_disturbance
from .scenario import box_sample_count, box_violation_tail, sample_box
from .set_membership import (
    FORMS,
    LPVParameterSet,
    OffsetParameterSet,
    UpdateRecord,
    box_template,
    lms_estimate,
    rate_bounds,
)

__all__ = ["confidence_support", "convex_hull_support", "author_support", "SymmetricUniform", "Uniform", "TruncatedNormal",
           "FAMILIES", "consistent_disturbance", "OffsetParameterSet", "LPVParameterSet", "UpdateRecord",
           "rate_bounds", "box_template", "lms_estimate", "FORMS", "sample_box", "box_violation_tail",
           "box_sample_count"]
