"""QNetwork: the paper's layer sizes, output shape and uint8 scaling."""

from dqn_agent.network import QNetwork
from dqn_agent.numerics import Numerics
import pytest
import torch
from torch.nn import functional


def paper_parameter_count(in_channels: int, n_actions: int) -> int:
    """Count the parameters of the paper's layers by hand (weights + biases)."""
    conv1 = 32 * in_channels * 8 * 8 + 32
    conv2 = 64 * 32 * 4 * 4 + 64
    conv3 = 64 * 64 * 3 * 3 + 64
    # 84 -> (84 - 8) / 4 + 1 = 20 -> (20 - 4) / 2 + 1 = 9 -> 9 - 3 + 1 = 7
    dense = 64 * 7 * 7 * 128 + 128
    output = 128 * n_actions + n_actions
    return conv1 + conv2 + conv3 + dense + output


def textbook_q_values(network: QNetwork, frames: torch.Tensor) -> torch.Tensor:
    """Return the Q-values written out: frames scaled to [0, 1], then layer after layer."""
    first = network.features[0]
    features = functional.conv2d(frames.float() / 255.0, first.weight, first.bias, stride=4)
    return network.head(network.features[1:](features))


def test_output_shape_for_one_paper_state():
    network = QNetwork(1, 3)
    q_values = network(torch.zeros(1, 1, 84, 84, dtype=torch.uint8))
    assert q_values.shape == (1, 3)


def test_parameter_count_matches_the_paper_layers():
    for in_channels, n_actions in ((1, 3), (4, 5)):
        network = QNetwork(in_channels, n_actions)
        count = sum(parameter.numel() for parameter in network.parameters())
        assert count == paper_parameter_count(in_channels, n_actions)
    assert paper_parameter_count(1, 3) == 473_763


def test_uint8_input_is_scaled_to_unit_range_inside():
    torch.manual_seed(0)
    network = QNetwork(2, 3)
    frames = torch.randint(0, 256, (5, 2, 84, 84), dtype=torch.uint8)
    expected = textbook_q_values(network, frames)
    assert torch.allclose(network(frames), expected)
    assert network(frames).shape == (5, 3)


def test_bfloat16_autocast_keeps_the_unit_range_scaling():
    torch.manual_seed(0)
    network = QNetwork(1, 3)
    frames = torch.randint(0, 256, (8, 1, 84, 84), dtype=torch.uint8)
    expected = textbook_q_values(network, frames)
    with torch.autocast('cpu', dtype=torch.bfloat16):
        q_values = network(frames)
    assert q_values.dtype == torch.bfloat16
    # bfloat16 keeps 8 significant bits: agreement to a few per cent of the Q-value spread.
    tolerance = 0.05 * float(expected.abs().max())
    assert torch.allclose(q_values.float(), expected, atol=tolerance)
    q_values.float().sum().backward()
    assert network.features[0].weight.grad is not None


@pytest.mark.parametrize('numerics', ['fp32/contiguous/direct',
                                      'fp32/channels_last/space_to_depth'])
def test_hooks_on_the_first_convolution_see_every_forward_pass(numerics):
    torch.manual_seed(0)
    network = QNetwork(1, 3).set_numerics(Numerics.parse(numerics))
    seen = []
    network.features[0].register_forward_hook(lambda module, inputs, output: seen.append(output))
    frames = torch.randint(0, 256, (4, 1, 84, 84), dtype=torch.uint8)
    q_values = network(frames)
    assert len(seen) == 1 and seen[0].shape == (4, 32, 20, 20)
    assert torch.allclose(q_values, textbook_q_values(network, frames), atol=1e-5)
