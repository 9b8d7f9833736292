"""The paper's convolutional Q-network (Section 2.3, Figure 5)."""

from line_camera.perception import STATE_SIZE
import torch
from torch import nn
from torch.nn import functional

from .numerics import BASELINE, Numerics

# Frames are uint8 levels; the network sees them scaled to [0, 1].
INPUT_SCALE = 1.0 / 255.0
# The first convolution: kernel 8, stride 4. Its kernel is two strides wide, so it is the
# same sum as a 2x2 convolution over 4x4 blocks of pixels moved into channels.
FIRST_KERNEL = 8
FIRST_STRIDE = 4


def space_to_depth(states: torch.Tensor, block: int) -> torch.Tensor:
    """Move each ``block`` x ``block`` patch of ``(N, C, H, W)`` into channels (C*block^2)."""
    batch, channels, height, width = states.shape
    patches = states.reshape(batch, channels, height // block, block, width // block, block)
    return patches.permute(0, 1, 3, 5, 2, 4).reshape(
        batch, channels * block * block, height // block, width // block)


class FirstConvolution(nn.Conv2d):
    """
    The first convolution (32@8x8 stride 4) of uint8 frames, with the 1/255 scaling inside.

    The levels 0..255 are exact in bfloat16 too, so under autocast the frames go straight to
    the compute type, and the [0, 1] scaling is folded into the weights: converting and
    dividing the batch's pixels cost a fifth of an update. ``first_layer`` and
    ``memory_format`` are how it computes (``Numerics``); the parameters are a plain
    ``Conv2d``'s either way.
    """

    def __init__(self, in_channels: int, out_channels: int, size: int) -> None:
        super().__init__(in_channels, out_channels, kernel_size=FIRST_KERNEL,
                         stride=FIRST_STRIDE)
        # The pixels it reads: its last window may stop short of the edge.
        self.span = FIRST_STRIDE * ((size - FIRST_KERNEL) // FIRST_STRIDE) + FIRST_KERNEL
        self.first_layer = BASELINE.first_layer
        self.memory_format = BASELINE.torch_memory_format

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """Return the feature maps of states ``(batch, C, H, W)`` of levels 0..255."""
        device = states.device.type
        dtype = (torch.get_autocast_dtype(device) if torch.is_autocast_enabled(device)
                 else torch.float32)
        weight = self.weight * INPUT_SCALE
        if self.first_layer == 'space_to_depth':
            # oneDNN's weight gradient of a one-channel 8x8/4 convolution is slow (9 of an
            # update's 35 ms on AVX2, against 2 ms for the 2x2 convolution over blocks).
            states = space_to_depth(states[..., :self.span, :self.span], FIRST_STRIDE)
            weight = space_to_depth(weight, FIRST_STRIDE)
            stride = 1
        else:
            stride = FIRST_STRIDE
        states = states.to(dtype, memory_format=self.memory_format)
        return functional.conv2d(states, weight, self.bias, stride)


class QNetwork(nn.Module):
    """
    Map stacked square grayscale frames (``size`` px, 84 by default) to one Q-value per action.

    Layers as in the paper: conv 32@8x8 stride 4, conv 64@4x4 stride 2, conv 64@3x3 stride 1,
    each with ReLU, a dense layer of 128 ReLU units and a linear output per action. The
    input is the raw uint8 state; the scaling to [0, 1] happens inside ``forward`` so the
    replay memory and every caller can keep frames as uint8.

    How it computes (not what) is ``numerics`` (see ``dqn_agent.numerics``, set with
    ``set_numerics``): the activations' memory layout, and whether the first convolution
    (``features[0]``, a ``FirstConvolution``) runs as written or as the same sum over
    space-to-depth blocks; the parameters and the state dict are the same either way.
    """

    def __init__(self, in_channels: int, n_actions: int, size: int = STATE_SIZE) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.n_actions = n_actions
        self.size = size
        self.features = nn.Sequential(
            FirstConvolution(in_channels, 32, size),
            nn.ReLU(),
            nn.Conv2d(32, 64, kernel_size=4, stride=2),
            nn.ReLU(),
            nn.Conv2d(64, 64, kernel_size=3, stride=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            flat_size = self.features(torch.zeros(1, in_channels, size, size)).shape[1]
        self.head = nn.Sequential(
            nn.Linear(flat_size, 128),
            nn.ReLU(),
            nn.Linear(128, n_actions),
        )
        self.numerics = BASELINE
        self.set_numerics(BASELINE)

    def set_numerics(self, numerics: Numerics) -> 'QNetwork':
        """Compute with ``numerics`` from now on (parameters keep their values); return self."""
        self.numerics = numerics
        self.features[0].first_layer = numerics.first_layer
        self.features[0].memory_format = numerics.torch_memory_format
        return self.to(memory_format=numerics.torch_memory_format)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """Return Q-values ``(batch, n_actions)`` for uint8 states ``(batch, C, H, W)``."""
        return self.head(self.features(states))
