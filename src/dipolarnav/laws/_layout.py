"""Slots of the packed parameter array that the compiled closed loop reads (see ``_kernel.pack``).

One place for the layout, so that the kernel and the control laws (:mod:`dipolarnav.laws`)
agree on it without importing each other.
"""

P_GOAL = 0  # goal position, 3 slots
P_NORMAL = 3  # goal heading n, 3 slots
P_INNER_RADIUS = 6  # R - r
P_K = 7
P_EPS = 8
P_K_U = 9
P_K_Z = 10
P_K_PHI = 11  # 3 slots
P_BIG_ROOT = 14  # 1e300**(1/k)
P_SLIDING_GAIN = 15
P_INTEGER_K = 16
P_DIPOLE = 17
# The control law's own slots.
P_LAW = 18  # law code (see dipolarnav.laws)
P_MAX_SPEED = 19  # bound on |u| (inf: none)
P_MAX_RATES = 20  # 3 slots: bounds on the law's rates (Euler rates, or body rates p, q, r)
P_GOAL_BANK = 23  # the goal's bank angle
P_LEVEL_ANGLE = 24  # heading error below which the bank levels to the goal bank
P_K_L = 25  # speed gain on |p - p_d| (0: the paper's speed law)
P_APPROACH_RATE = 26  # bound on |u| / |p - p_d|, 1/s (inf: none)
N_PARAMS = 27
