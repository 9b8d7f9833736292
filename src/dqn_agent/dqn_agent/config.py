"""
Every DQN hyperparameter in one typed dataclass, mapped 1:1 onto ROS parameters.

Three presets:

* ``paper`` reproduces the paper: Table 2 reward, plain DQN with the squared loss of its
  eq. (6), one-step targets, single frames, the three paper actions, the default track only,
  always starting at the track's start pose.
* ``default`` is the setup measured on this task (see each field's doc): the ``progress``
  reward (Table 2's structure without its flaws: turns pay only toward the line, accuracy
  below 80 px pays, and it is paid per cm of progress along the track, so a step not spent
  driving on costs), a lost line ends the episode, Double DQN, Huber loss with gradient
  clipping, 3-step returns, random start poses, both driving directions (reversed tracks and
  mirrored frames), several tracks, a randomized world (``domain_randomization``).
* ``joins`` is the default plus the setting that first lapped all of the generalization
  suite's acute joins, in one run of several (docs/benchmarks.md, 2026-12-24): state marks,
  a 60-frame ``lost_line_patience`` at -0.25 a frame, the reward on the image moment, a
  reversal cost, ground-truth shaping while the line is out of view, VNS demonstrating a
  quarter of the episodes of the first 40,000 steps and half of the starts on tracks with a
  join just before it; since a later round, prioritized replay too (on three seeds, 21, 22
  and 20 of the suite's 24 lapped, against 14, 17 and 19 without it); since the round after
  that, two acute joins among the held-out tracks, driven at a 60-frame patience, so that
  ``best.pt`` can be a snapshot that gets through one. Not the default: no seed laps every
  join yet.

Why ``progress`` is the default reward (``benchmarks/learning_benchmark.py
--reward-alignment``): an agent maximises its reward per step, so we scored the image-moment
baseline driving with dead bands of 0-120 px on the rectangle error, and behaviours that do
not drive on (standing still, turning in place), one lap of each evaluation track, under each
reward. Table 2 and ``corrected`` pay most for a 60 px dead band (RMSE 54 px; 20 px tracks at
24 px but earns less), so they cannot lead to the 50 px target; ``precision`` and ``progress``
pay most for 30 px (RMSE 30 px, every lap completed). ``precision`` pays 0 for turning in
place toward the line, however long: a parked robot scores 0.000 per step, above the 120 px
dead band's -0.091. Under ``progress`` it scores -0.250 (turning in place less), below every
dead band that drives, even 120 px (-0.135); the four tracks, 2026-12-17. Trained with
``precision`` in the randomized world, two of three seeds' ``best.pt`` turned left and right
in turn where a sharp corner comes into view on seed:1002 and never finished that lap; with
``progress`` all three lapped all of the report's four tracks, below VNS's RMSE on each, and
completed as many of the generalization suite's tracks (18, 18 and 19 of 24, against 18, 19
and 19), but lapped every held-out track first at 60,000, 80,000 and 60,000 steps instead of
50,000, 10,000 and 40,000 (2026-12-22, docs/benchmarks.md). Four teardrop tracks
(``acute:1``, ``acute:2``, both ways) among the training tracks brought that to 50,000, 50,000
and 60,000 (the same seeds, suite 19, 18 and 20 of 24, all of the report's four lapped), so
they are among the defaults, though no run laps an acute join of the suite yet. With a 30-frame
``lost_line_patience`` as well it lapped them later still (2026-12-18), so the patience stays
a switch, off. ``domain_randomization`` is on: with ``precision`` and no patience,
checkpoints of three plain-world default runs completed 9, 10, 12 and (one earlier run) 20 of
the suite's 24 tracks, parking on the others (thin lines, zigzags), where a randomized run's
completed 18, at the same wall time (docs/benchmarks.md).

Epsilon convention: the paper's eq. (2) takes the greedy action when ``random < eps``; we use
the standard convention (explore with probability ``eps``), so ``epsilon_start=1`` means fully
random at the start, as the paper's text describes.

The paper gives no values for gamma, learning rate, replay size, schedules or the target
period (its Table 3 is not legible). Where a field's doc says "measured", the value was picked
by training runs on this task; the others follow common DQN practice (CleanRL / SB3) scaled to
a task that is learned in about 10^5 steps.
"""

from dataclasses import dataclass, replace
from typing import Any

from line_camera.perception import PerceptionConfig, STATE_SIZE
from line_follow_contract.settings import ParameterError, setting, Settings

from .numerics import ALL_NAMES
from .reward import REWARD_ERRORS

# The DQN side's name for a refused setting; every DqnConfig error is one.
ConfigError = ParameterError

LOSSES = ('mse_half', 'huber')
ACTION_SET_NAMES = ('paper', 'wide')
REWARD_NAMES = ('paper', 'corrected', 'precision', 'progress')
LEARNERS = ('sync', 'thread', 'process')
CPU_AFFINITIES = ('auto', 'none')
DEVICES = ('auto', 'cpu', 'cuda')
NUMERICS_SETTINGS = ('auto', 'measure') + ALL_NAMES
# Procedural seeds that no preset trains on and the report does not drive (seed:1001..1003).
HELD_OUT_TRACKS = ('seed:901', 'reversed:seed:902', 'seed:903')
# Parameters of older runs that no longer exist; a resumed run ignores them.
RETIRED_PARAMETERS = ('bf16_autocast',)  # the numerics are timed, not read off a flag
# Parameters added since a run may have been saved, at the values that reproduce such a run
# where the default does something else.
ADDED_PARAMETERS = {'lost_line_patience': 0, 'domain_randomization': False}


@dataclass(frozen=True)
class DqnConfig(Settings):
    """
    All hyperparameters of a DQN training run (defaults = the ``default`` preset).

    Frozen and valid by construction; a changed copy comes from ``dataclasses.replace`` or
    ``DqnConfig.from_values``, which validate it again.
    """

    seed: int = setting(0, 'Seed of network init, exploration, replay sampling and episode '
                           'plans: same seed and settings give the same run', 0, 2**31 - 1)
    total_steps: int = setting(80_000, 'Environment steps to train for (measured with these '
                                       'defaults and one robot: every held-out track first '
                                       'lapped at 40-60k steps, in 8 runs of 5 seeds; 80k '
                                       'leaves a margin)', 1, 10**9)
    gamma: float = setting(0.99, 'Discount factor of future rewards', 0.0, 1.0)
    learning_rate: float = setting(1e-4, 'Adam learning rate', 1e-7, 1.0)
    adam_eps: float = setting(1.5e-4, 'Adam epsilon (the Rainbow / Dopamine value for DQN on '
                                      'images)', 1e-10, 1.0)
    batch_size: int = setting(32, "Transitions per update (the paper's batch_size)", 1, 4096)
    replay_capacity: int = setting(100_000, 'Replay ring size in frames (84x84 uint8: '
                                            '7 kB each, 100k = 0.7 GB)', 100, 10**7)
    learning_starts: int = setting(2_000, 'Environment steps of experience before the first '
                                          'update', 0, 10**8)
    train_frequency: int = setting(4, 'Environment steps per update (one batch per 4 steps)',
                                   1, 1000)
    target_update_interval: int = setting(250, 'Updates between copies of the online network '
                                               'into the target network (250 updates = 1000 '
                                               'steps)', 1, 10**7)
    epsilon_start: float = setting(1.0, 'Exploration probability at step 0', 0.0, 1.0)
    epsilon_end: float = setting(0.05, 'Exploration probability after the decay', 0.0, 1.0)
    epsilon_decay_steps: int = setting(20_000, 'Steps of linear decay from epsilon_start to '
                                               'epsilon_end', 1, 10**9)
    double_dqn: bool = setting(True, 'Double DQN targets: the online network picks the next '
                                     'action, the target network values it')
    loss: str = setting('huber', "TD loss: mse_half = the paper's eq. (6) 1/2 (target - Q)^2, "
                                 'huber = smooth L1', choices=LOSSES)
    max_grad_norm: float = setting(10.0, 'Clip the gradient to this global L2 norm (0 = off)',
                                   0.0, 1e6)
    prioritized_replay_alpha: float = setting(
        0.0, 'Prioritized replay: draw transitions in proportion to (|TD error| + 0.001) ** '
        'this (Schaul et al. 2016, proportional; 0.6 is theirs); 0 = uniform, as SB3 and the '
        'paper', 0.0, 2.0)
    prioritized_replay_beta0: float = setting(
        0.4, 'Prioritized replay: importance-sampling exponent at step 0, raised linearly to '
        '1 at total_steps (0.4 as in Schaul et al.)', 0.0, 1.0)
    n_step: int = setting(3, 'Steps of reward summed before bootstrapping (1 = the paper)',
                          1, 100)
    frame_stack: int = setting(1, 'Consecutive state frames given to the network (1 = the '
                                  'paper)', 1, 16)
    state_size: int = setting(STATE_SIZE, 'Side of the square state image in px: the '
                                          "network's input, line_camera's state_size in the "
                                          'graph train starts', 8, 1024)
    action_set: str = setting('paper', 'Actions: paper = L0.5 F0.2 R0.5, wide adds '
                                       'forward-and-turn actions', choices=ACTION_SET_NAMES)
    reward: str = setting('progress', 'Reward: paper = Table 2 as written, corrected = '
                                      'turns earn +0.5 only toward the line, precision = '
                                      'also rewards small errors below 80 px, progress = '
                                      'precision paid per cm of ground-truth progress along '
                                      'the track, standing or turning in place costs',
                          choices=REWARD_NAMES)
    max_episode_steps: int = setting(1_500, 'Steps after which an episode is truncated (not '
                                            'terminated)', 1, 10**8)
    lost_line_patience: int = setting(0, 'Frames in a row off the line (lost, or |error| > '
                                      '220 px) before the episode terminates; each costs '
                                      "the reward's -2, so the policy can learn to find "
                                      'the line again (0 = the paper: terminate at once)',
                                      0, 10**6)
    wrong_way_distance: float = setting(0.0, 'Terminate the episode (at -2) once the '
                                             'ground-truth progress along the track falls '
                                             "this far (m) below the episode's best: the "
                                             'robot turned round (0 = never)', 0.0, 100.0)
    off_line_reward: float = setting(-2.0, 'Reward of each frame off the line while '
                                           'lost_line_patience lasts (the frame that ends the '
                                           'episode costs -2 whatever this is; -2 = the '
                                           "reward's own)", -100.0, 0.0)
    reward_error: str = setting('rectangle', 'Error the reward scores while the line is in '
                                             "view: rectangle = the paper's /line_error, moment "
                                             "= the image moment's, which does not jump when a "
                                             'second leg of a join comes into view',
                                choices=REWARD_ERRORS)
    turn_reversal_cost: float = setting(0.0, 'Cost of a turn that reverses the turn before it '
                                             '(0 = none)', 0.0, 100.0)
    off_line_shaping: float = setting(0.0, 'Weight k of the potential-based shaping k '
                                           '(|x_prev| - gamma |x|) on the ground-truth '
                                           'cross-track distance x (m), paid on steps that '
                                           'start or end off the line (0 = none)',
                                      0.0, 10_000.0)
    state_marks: bool = setting(False, 'Draw black 6x6 marks into the state image: the '
                                       'previous action (top row: left, centre or right) and, '
                                       'while the line is out of view, the side it was last '
                                       'seen on; the checkpoint keeps the setting, so drive '
                                       'and the report draw them too')
    demonstration_share: float = setting(0.0, 'Share of the episodes that the VNS baseline '
                                              '(10 px dead band, searching toward the side '
                                              'the line was last seen on) drives, at '
                                              'epsilon_end exploration; their transitions '
                                              'go to the replay memory like any other', 0.0,
                                         1.0)
    demonstration_steps: int = setting(0, 'Steps during which demonstration episodes start '
                                          '(0 = the whole run)', 0, 10**9)
    join_start_share: float = setting(0.0, 'Share of the episodes on tracks with a join (a '
                                           'turn of more than 120 degrees within 20 cm) that '
                                           'start 0.3-1.2 m before it, on the line', 0.0, 1.0)
    random_start: bool = setting(True, 'Start each episode at a seeded random pose on the line '
                                       'instead of the track start')
    domain_randomization: bool = setting(
        True, 'Train in a randomized world: a new line width, floor look, lighting, camera '
        "pose and wheel slip every episode (the simulator's randomize_* settings); held-out "
        'evaluation and the report never randomize')
    mirror_augmentation: bool = setting(True, 'Also learn from horizontally flipped frames with '
                                              'left and right swapped (half of every batch)')
    train_tracks: list[str] = setting(
        ['default', 'reversed:default', 'seed:1', 'reversed:seed:1', 'seed:2',
         'reversed:seed:2', 'seed:3', 'reversed:seed:3', 'acute:1', 'reversed:acute:1',
         'acute:2', 'reversed:acute:2'],
        "Track specs trained on in turn, one per episode ('default', a built-in name, "
        "'seed:N', 'KIND:N' of a procedural kind, a YAML path, each optionally prefixed "
        "'reversed:')")
    robots: int = setting(1, 'Robots trained on at once, one learner and one replay memory for '
                             'all: 1 = the graph in the root namespace; N > 1 = N actor graphs '
                             'under /robot_0 .. /robot_{N-1}, each with its own tracks and seeds',
                          1, 64)
    checkpoint_interval: int = setting(10_000, 'Steps between checkpoints (last.pt)', 1, 10**9)
    eval_interval: int = setting(10_000, 'Steps between held-out evaluations: the greedy policy '
                                         'drives one lap of each eval_tracks track in a child '
                                         'process while training goes on (eval.csv; best.pt '
                                         'is the best evaluation); 0 = none', 0, 10**9)
    eval_tracks: list[str] = setting(
        list(HELD_OUT_TRACKS),
        'Tracks of the held-out evaluation, never trained on (and not the seed:1001..1003 of '
        'the report, so what selects best.pt is not what reports it)')
    eval_max_steps: int = setting(3_000, 'Step budget of one held-out lap (a lap of a '
                                         'procedural track takes 450-700 steps)', 10, 10**6)
    eval_lost_patience: int = setting(10, 'Frames in a row without the line that end a '
                                          'held-out lap as lost (10 = the report; its '
                                          '--suite gives 60, time enough to find the line '
                                          'again past an acute join)', 1, 10**6)
    save_replay: bool = setting(False, 'Store the replay memory in checkpoints (large: '
                                       'replay_capacity x 7 kB)')
    torch_threads: int = setting(1, 'torch intra-op threads (1: leaves the other core to '
                                    'rendering and the other nodes)', 1, 256)
    learner: str = setting('process', 'sync = updates inline (deterministic), thread = '
                                      'updates in a background thread overlapped with acting, '
                                      'process = in a learner process (shared-memory replay '
                                      'and weights; no GIL shared with acting)',
                           choices=LEARNERS)
    cpu_affinity: str = setting('auto', 'With learner=process: auto = the learner process runs '
                                        'on the last torch_threads CPUs and the acting process '
                                        '(with the nodes it starts) on the others, where there '
                                        'are more CPUs than torch_threads; none = the OS '
                                        'places them', choices=CPU_AFFINITIES)
    numerics: str = setting('auto', 'How the Q-network computes (dtype/layout/first layer, '
                                    'see dqn_agent.numerics): auto = the fastest of the '
                                    'candidates timed on this machine (cached per CPU and '
                                    'torch version), measure = time them again now, or one '
                                    'candidate forced', choices=NUMERICS_SETTINGS)
    device: str = setting('auto', 'Where the networks act and learn: auto = CUDA where the '
                                  'installed torch has it, else the CPU', choices=DEVICES)

    @property
    def state_shape(self) -> tuple[int, int]:
        """Return the shape of one state image: ``(state_size, state_size)``."""
        return (self.state_size, self.state_size)

    def perception(self, base: PerceptionConfig | None = None) -> PerceptionConfig:
        """Return ``base`` (default: the defaults) making state images of this config's size."""
        return replace(base or PerceptionConfig(), state_size=self.state_size)

    def check(self) -> None:
        """Refuse empty track lists: no track to train on, none to evaluate on."""
        if self.demonstration_share and self.action_set != 'paper':
            raise ConfigError('demonstration_share needs action_set paper: the demonstrator '
                              '(VNS) drives with the paper actions')
        if not self.train_tracks or not all(self.train_tracks):
            raise ConfigError('train_tracks needs at least one non-empty track spec')
        if self.eval_interval and (not self.eval_tracks or not all(self.eval_tracks)):
            raise ConfigError('eval_tracks needs at least one non-empty track spec (or set '
                              'eval_interval to 0)')


PRESETS: dict[str, dict[str, Any]] = {
    'default': {},
    'paper': {
        'reward': 'paper',
        'lost_line_patience': 0,
        'double_dqn': False,
        'loss': 'mse_half',
        'max_grad_norm': 0.0,
        'n_step': 1,
        'frame_stack': 1,
        'action_set': 'paper',
        'random_start': False,
        'domain_randomization': False,
        'mirror_augmentation': False,
        'train_tracks': ['default'],
    },
    # The setting of the first DQN to lap all 24 tracks of the generalization suite, acute
    # joins included (one seed of several), with prioritized replay, which lapped more of them
    # on each of three seeds (docs/benchmarks.md, 2026-12-24).
    'joins': {
        'lost_line_patience': 60,
        'off_line_reward': -0.25,
        'reward_error': 'moment',
        'turn_reversal_cost': 1.0,
        'off_line_shaping': 50.0,
        'state_marks': True,
        'demonstration_share': 0.25,
        'demonstration_steps': 40_000,
        'join_start_share': 0.5,
        'prioritized_replay_alpha': 0.6,
        # Held-out joins, driven with the suite's patience, let best.pt be a snapshot that
        # gets through one: at patience 10 no snapshot laps a join, so joins never ranked.
        'eval_tracks': [*HELD_OUT_TRACKS, 'acute:901', 'reversed:acute:902'],
        'eval_lost_patience': 60,
    },
}


def saved_config(values: dict[str, Any]) -> DqnConfig:
    """
    Return the config a checkpoint saved: its retired names ignored, later ones filled in.

    A checkpoint of an earlier version lacks the parameters added since: they take the
    value of ``ADDED_PARAMETERS`` that reproduces that version, else their default
    (``state_size``: 84 is what every earlier version used).
    """
    return DqnConfig.from_values({**ADDED_PARAMETERS, **{
        name: value for name, value in values.items() if name not in RETIRED_PARAMETERS}})


def preset(name: str, **overrides: Any) -> DqnConfig:
    """Return the named preset with ``overrides`` applied, validated."""
    if name not in PRESETS:
        raise ConfigError(f'unknown preset {name!r}; choose one of {", ".join(PRESETS)}')
    return DqnConfig.from_values({**PRESETS[name], **overrides})
