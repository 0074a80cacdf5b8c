"""
reff_reward: the effective-resistance intrinsic reward, free of ROS.

Modules, in pipeline order: :mod:`scan_model` (ranges to vicinities),
:mod:`segmentation` (Algorithm 2), :mod:`graph` (Algorithm 1),
:mod:`effective_resistance` (eq. 2 and kappa), :mod:`intrinsic_reward`
(r_int and eq. 1) and :mod:`effective_resistance_reward` (all of it per step).

Importing the package first points Numba's cache at a directory keyed to the sources
of every kernel (:mod:`kernel_cache`), so compiled code is never stale.
"""

from reff_reward.kernel_cache import configure as _configure_kernel_cache

_configure_kernel_cache()
