"""
How the Q-network computes on the machine that runs it, chosen by timing, never by a flag.

A ``Numerics`` names three choices that change speed, not what is computed (to float
tolerance; bf16 to its 8 significant bits): the compute dtype (fp32, or bf16 autocast), the
activations' memory layout (contiguous or channels_last) and the first convolution's form
(as written, or the same sum over space-to-depth blocks). Which is fastest depends on the CPU
and on oneDNN: ``torch.ops.mkldnn._is_mkldnn_bf16_supported()`` is True on AVX-512 CPUs
without AVX512_BF16, where bf16 autocast is 2.2x slower than fp32, and channels_last is 2x
faster on one AVX2 CPU and slower on another. So ``choose`` times the candidates, interleaved
and repeated, and keeps the baseline (fp32, contiguous, as written) unless another is clearly
faster. Measured choices are cached per machine and torch version (``cache_path``).
"""

from dataclasses import dataclass
import hashlib
import itertools
import json
import os
from pathlib import Path
import platform
import statistics
import tempfile
from typing import Callable, Sequence

import torch

DTYPES = ('fp32', 'bf16')
MEMORY_FORMATS = ('contiguous', 'channels_last')
FIRST_LAYERS = ('direct', 'space_to_depth')
# A candidate replaces the baseline only when its median time is at least this much lower:
# closer than that, the machine's own drift decides (it moves by 10-60% within minutes).
SWITCH_MARGIN = 0.05
# After the first round, a candidate slower than this many times the fastest is not timed
# again (bf16 emulated in software costs 10x an fp32 update on AVX2).
DROP_FACTOR = 2.0
CACHE_VERSION = 1


@dataclass(frozen=True)
class Numerics:
    """One way to compute the Q-network: dtype, memory layout, first convolution's form."""

    dtype: str = 'fp32'
    memory_format: str = 'contiguous'
    first_layer: str = 'direct'

    def __post_init__(self) -> None:
        """Refuse values outside the known choices."""
        for value, allowed in ((self.dtype, DTYPES), (self.memory_format, MEMORY_FORMATS),
                               (self.first_layer, FIRST_LAYERS)):
            if value not in allowed:
                raise ValueError(f'numerics {value!r} is not one of {", ".join(allowed)}')

    @property
    def name(self) -> str:
        """Return the name used in parameters, logs and caches, e.g. 'fp32/contiguous/direct'."""
        return f'{self.dtype}/{self.memory_format}/{self.first_layer}'

    @classmethod
    def parse(cls, name: str) -> 'Numerics':
        """Return the Numerics of ``name`` (as ``name`` writes it); ValueError otherwise."""
        parts = name.split('/')
        if len(parts) != 3:
            raise ValueError(f'numerics {name!r} is not DTYPE/LAYOUT/FIRST_LAYER, e.g. '
                             f'{BASELINE.name}')
        return cls(*parts)

    @property
    def torch_memory_format(self) -> torch.memory_format:
        """Return the torch memory format of the activations."""
        return (torch.channels_last if self.memory_format == 'channels_last'
                else torch.contiguous_format)

    def autocast(self, device: torch.device) -> torch.autocast:
        """Return the autocast context that computes in this dtype on ``device``."""
        return torch.autocast(device.type, dtype=torch.bfloat16, enabled=self.dtype == 'bf16')


BASELINE = Numerics()
ALL_NAMES = tuple(Numerics(*choice).name
                  for choice in itertools.product(DTYPES, MEMORY_FORMATS, FIRST_LAYERS))


def candidates(device: torch.device) -> list[Numerics]:
    """Return what can run on ``device``, the baseline first (bf16 only where torch offers it)."""
    offers_bf16 = device.type == 'cpu' or (device.type == 'cuda'
                                           and torch.cuda.is_bf16_supported())
    dtypes = DTYPES if offers_bf16 else ('fp32',)
    return [Numerics(*choice)
            for choice in itertools.product(dtypes, MEMORY_FORMATS, FIRST_LAYERS)]


def choose(options: Sequence[Numerics], measure: Callable[[Numerics], float],
           rounds: int = 3) -> tuple[Numerics, dict[str, float]]:
    """
    Time ``options`` (``measure`` returns seconds of one trial) and return the fastest.

    Rounds interleave the candidates so that a machine changing speed slows them all alike;
    each one's median counts. The first option is the baseline: another replaces it only
    when faster by ``SWITCH_MARGIN``. Returns the choice and every median in milliseconds.
    """
    baseline = options[0]
    trials: dict[Numerics, list[float]] = {option: [] for option in options}
    alive = list(options)
    for round_index in range(rounds):
        for option in alive:
            trials[option].append(measure(option))
        if round_index == 0:
            fastest = min(trial[0] for trial in trials.values())
            alive = [option for option in alive
                     if option == baseline or trials[option][0] <= DROP_FACTOR * fastest]
    medians = {option: statistics.median(times) for option, times in trials.items()}
    best = min(alive, key=medians.__getitem__)
    if medians[best] > (1.0 - SWITCH_MARGIN) * medians[baseline]:
        best = baseline
    return best, {option.name: 1000.0 * seconds for option, seconds in medians.items()}


def _cpuinfo() -> dict[str, str]:
    """Return the first value of each key of /proc/cpuinfo (empty where there is none)."""
    cpuinfo: dict[str, str] = {}
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as lines:
            for line in lines:
                name, _, value = line.partition(':')
                cpuinfo.setdefault(name.strip(), value.strip())
    except OSError:
        pass
    return cpuinfo


def machine_key() -> dict[str, str]:
    """Return what identifies this machine's arithmetic: CPU model and flags, torch, threads."""
    cpuinfo = _cpuinfo()
    flags = cpuinfo.get('flags', cpuinfo.get('Features', ''))
    return {'cpu': cpuinfo.get('model name') or platform.processor() or platform.machine(),
            'cpu_flags_sha1': hashlib.sha1(flags.encode()).hexdigest()[:12],
            'torch': torch.__version__, 'threads': str(torch.get_num_threads())}


def describe_cpu() -> str:
    """Return the CPU model, count and the vector flags that matter here, for reports."""
    cpuinfo = _cpuinfo()
    flags = set(cpuinfo.get('flags', '').split())
    vector = [flag for flag in ('avx2', 'avx512f', 'avx512_vnni', 'avx512_bf16', 'amx_bf16',
                                'amx_tile') if flag in flags]
    # A virtual machine often names only the brand ("AMD EPYC"): family and model tell
    # its generations apart.
    generation = (f' (family {cpuinfo["cpu family"]} model {cpuinfo["model"]})'
                  if 'cpu family' in cpuinfo and 'model' in cpuinfo else '')
    return (f'{cpuinfo.get("model name", platform.machine())}{generation}, {os.cpu_count()} '
            f'CPUs, flags: {" ".join(vector) or "none of avx2/avx512/amx"}; '
            f'torch {torch.__version__}')


def cache_path() -> Path:
    """Return the cache file of measured choices (under ``$XDG_CACHE_HOME`` or ~/.cache)."""
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return Path(base) / 'dqn_agent' / 'numerics.json'


def _cache_id(key: dict[str, str]) -> str:
    return hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()


def read_cached(key: dict[str, str]) -> dict | None:
    """Return the cached entry for ``key`` (None where absent or unreadable: measure again)."""
    try:
        document = json.loads(cache_path().read_text(encoding='utf-8'))
        entry = document['entries'][_cache_id(key)]
        Numerics.parse(entry['choice'])
        return entry if document.get('version') == CACHE_VERSION else None
    except (OSError, ValueError, KeyError, TypeError):
        return None


def write_cached(key: dict[str, str], entry: dict) -> None:
    """Store ``entry`` for ``key``, atomically; a cache that cannot be written is skipped."""
    path = cache_path()
    try:
        document = json.loads(path.read_text(encoding='utf-8'))
        if document.get('version') != CACHE_VERSION or not isinstance(document['entries'], dict):
            raise ValueError('other version')
    except (OSError, ValueError, KeyError, TypeError):
        document = {'version': CACHE_VERSION, 'entries': {}}
    document['entries'][_cache_id(key)] = {**entry, 'key': key}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile('w', dir=path.parent, prefix='.numerics.',
                                         suffix='.tmp', delete=False,
                                         encoding='utf-8') as handle:
            json.dump(document, handle, indent=1, sort_keys=True)
        os.replace(handle.name, path)
    except OSError:
        pass
