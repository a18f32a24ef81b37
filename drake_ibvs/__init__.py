"""Image-based visual servoing under large pose discrepancy with an uncalibrated stereo rig.

Park & Chung, IEEE T-RA 19(2), 2003, as a Drake systems-framework diagram.
"""

from drake_ibvs.errors import DrakeIbvsError

__all__ = ["DrakeIbvsError"]
__version__ = "0.1.0"
