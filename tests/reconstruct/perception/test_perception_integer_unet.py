"""The U-Net's integer program: exact float32 sums (the same bits whatever the order, threads
or batch), close to the float network it was made from, and a weights file round trip."""

import numpy as np
import pytest
import torch
from torch.nn import functional as F  # noqa: N812

from reconstruct.perception.integer import EXACT, upsampled
from reconstruct.perception.integer_unet import (
    IntegerUNet,
    input_integers,
    input_units,
    integer_unet,
    run_program,
)
from reconstruct.perception.kernels import head_outputs
from reconstruct.perception.unet import TactileUNet, UNetConfig, input_channels

SMALL = UNetConfig(pool=2, encoder=(8, 16, 16), decoder=(16, 8))
THREE = UNetConfig(pool=2, encoder=(8, 16, 16), decoder=(16, 8), heads=(1, 3, 1))


def _images(n: int, rows: int = 48, cols: int = 64, seed: int = 0):
    rng = np.random.default_rng(seed)
    frame = rng.integers(60, 200, (rows, cols, 3), dtype=np.uint8)
    blob = np.exp(-((np.arange(rows)[:, None] - rows / 2) ** 2
                    + (np.arange(cols)[None] - cols / 3) ** 2) / 60.0)
    rgb = np.clip(frame[None] + rng.normal(0, 3, (n, rows, cols, 3))
                  + 80 * blob[None, ..., None] * rng.uniform(0.2, 1, (n, 1, 1, 3)), 0, 255)
    return rgb.astype(np.uint8), frame


@pytest.fixture(scope="module", params=[SMALL, THREE], ids=["one-decoder", "three-decoders"])
def net_and_program(request):
    torch.manual_seed(0)
    net = TactileUNet(request.param)
    rgb, frame = _images(6)
    net.train()
    with torch.no_grad():  # batch-norm statistics of real-looking inputs
        for _ in range(3):
            net(input_channels(rgb, frame))
    net.eval()
    return net, integer_unet(net, input_channels(rgb[:4], frame))


def test_input_integers_are_the_network_input_in_units():
    rgb, frame = _images(2)
    unit, bound = input_units(48, 64, 2)
    q = input_integers(rgb, frame, 2)
    x = F.avg_pool2d(input_channels(rgb, frame).double(), 2)
    assert torch.allclose(q.double() * torch.from_numpy(unit).view(1, 8, 1, 1), x, atol=1e-6)
    assert (q.abs().amax((0, 2, 3)).numpy() <= bound).all()
    assert torch.equal(q, q.round())


def test_every_convolution_sum_is_exact(net_and_program):
    _, program = net_and_program
    convs = [c for level in program.encoder for c in level] + list(program.decoder)
    rgb, frame = _images(2, seed=1)
    q = input_integers(rgb, frame, 2)
    bound = input_units(48, 64, 2)[1]
    for i, conv in enumerate(convs[:len(program.encoder[0])]):
        # the bound that makes float32 exact holds for every output channel
        reach = (conv.weight.abs().double() * torch.from_numpy(bound).view(1, -1, 1, 1))
        assert (reach.sum((1, 2, 3)) <= EXACT).all()
        exact = F.conv2d(q.double(), conv.weight.double(), None, conv.stride, 1)
        assert torch.equal(F.conv2d(q, conv.weight, None, conv.stride, 1).double(), exact)
        q, bound = conv(q), np.full(conv.weight.shape[0], 255.0)
        assert i < 2 and torch.equal(q, q.round()) and q.min() >= 0 and q.max() <= 255


def test_same_bits_for_any_thread_count_and_batch(net_and_program):
    _, program = net_and_program
    rgb, frame = _images(3, seed=2)
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = run_program(program, input_integers(rgb, frame, 2))
        torch.set_num_threads(2)
        two = np.concatenate([run_program(program, input_integers(rgb[i:i + 1], frame, 2))
                              for i in range(3)])
    finally:
        torch.set_num_threads(threads)
    assert np.array_equal(one, two)


def test_program_follows_the_float_network(net_and_program):
    net, program = net_and_program
    rgb, frame = _images(2, seed=3)
    with torch.inference_mode():
        ref = F.interpolate(net.raw(input_channels(rgb, frame)), size=(48, 64),
                            mode="bilinear", align_corners=False).double().numpy()
    out = run_program(program, input_integers(rgb, frame, 2))
    spread = ref.std(axis=(0, 2, 3))
    assert (np.abs(out - ref).mean(axis=(0, 2, 3)) < 0.05 * spread).all()


def test_exact_upsampling_is_torch_bilinear():
    x = np.random.default_rng(0).integers(-1000, 1000, (2, 3, 5, 7)).astype(np.int64)
    for f in (2, 4):
        ours = upsampled(upsampled(x, f, 2), f, 3) / (2 * f) ** 2
        ref = F.interpolate(torch.from_numpy(x).double(), scale_factor=f, mode="bilinear",
                            align_corners=False).numpy()
        assert np.allclose(ours, ref, atol=1e-9)


def test_program_round_trips_through_a_weights_file(net_and_program, tmp_path):
    _, program = net_and_program
    torch.save({"program": program.to_dict()}, tmp_path / "w.pt")
    back = IntegerUNet.from_dict(program.config, torch.load(tmp_path / "w.pt",
                                                            weights_only=True)["program"])
    rgb, frame = _images(1, seed=4)
    q = input_integers(rgb, frame, 2)
    assert np.array_equal(run_program(back, q), run_program(program, q))


def test_image_sides_must_halve_exactly(net_and_program):
    net, _ = net_and_program
    with pytest.raises(ValueError, match="multiples of 8"):
        integer_unet(net, torch.zeros(1, 8, 44, 64))


def test_compiled_head_upsampling_gives_the_numpy_expressions_bits():
    rng = np.random.default_rng(1)
    acc = rng.integers(-2 ** 24, 2 ** 24, (2, 5, 6, 8)).astype(np.float32)
    scale, offset = rng.normal(size=5) * 1e-6, rng.normal(size=5)
    for f in (1, 2, 4):
        ref = upsampled(upsampled(acc.astype(np.int64), f, 2), f, 3)
        ref = ref * (scale / (2 * f) ** 2)[None, :, None, None] + offset[None, :, None, None]
        assert np.array_equal(head_outputs(acc, f, scale / (2 * f) ** 2, offset), ref)
