"""Task phases (the observation's first column, SPEC): grasped insertion, scripted release, seating."""

PHASE_GRASPED = 0.0  # the book is held and inserted
PHASE_RELEASE = 0.5  # scripted open -> retreat -> reclose (bookrl.control.release); the policy has no say
PHASE_POST = 1.0  # released: the closed gripper pushes the book to its seat
PHASE_NAMES = {PHASE_GRASPED: "grasped insertion", PHASE_RELEASE: "release", PHASE_POST: "post-release seating"}
