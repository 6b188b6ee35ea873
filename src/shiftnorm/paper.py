"""Facts of the paper that several modules need, in one place (light to import: no dm_control)."""

# The nine DeepMind Control tasks of the paper (Table 1 / Table 2), in Table 2's order.
PAPER_TASKS = (
    "cartpole_swingup",
    "finger_spin",
    "pendulum_swingup",
    "walker_walk",
    "cheetah_run",
    "hopper_hop",
    "quadruped_walk",
    "reacher_easy",
    "walker_run",
)

PAPER_AGENTS = ("shiftnorm", "drqv2", "sac", "ddpg")  # Table 2

# Every suite task's time limit, in frames (so a return is at most 1000, one reward <= 1 per frame)
DMC_EPISODE_FRAMES = 1000
