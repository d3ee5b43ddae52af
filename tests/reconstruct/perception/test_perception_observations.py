"""Observations with a learned perception come from the images alone."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from reconstruct.observations import TactileObservations
from reconstruct.perception.integer_unet import integer_unet
from reconstruct.perception.unet import TactileUNet, UNetConfig, input_channels
from tactbench.dataset import open_dataset
from tactbench.errors import TactbenchError


def _touches(presses):
    with open_dataset(presses[1]) as ds:
        return ds.read(ds.object_ids[0]).touches, ds.sensor


def _scrambled(touches):
    """The same images with every oracle array replaced by other values."""
    rng = np.random.default_rng(0)
    shape = touches.height.shape
    return replace(
        touches,
        height=rng.uniform(0, 1e-3, shape).astype(np.float32),
        gel=rng.uniform(0, 1e-3, shape).astype(np.float32),
        depth=rng.uniform(0.019, 0.02, shape).astype(np.float32),
        normal=np.tile(np.float32([0, 0, -1]), (*shape, 1)),
        mask=rng.random(shape) < 0.5,
        contact_point=rng.normal(size=touches.contact_point.shape),
    )


@pytest.fixture(scope="module")
def unet_weights(tmp_path_factory):
    torch.manual_seed(0)
    net = TactileUNet(UNetConfig()).eval()
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (2, 240, 320, 3), dtype=np.uint8)
    program = integer_unet(net, input_channels(images, images[0]))
    path = tmp_path_factory.mktemp("unet") / "unet.pt"
    torch.save({"kind": "unet", "sensor": "gelsight-mini", "net": UNetConfig().to_dict(),
                "state_dict": net.state_dict(), "program": program.to_dict()}, path)
    return path


@pytest.mark.parametrize("kind", ["mlp-poisson", "unet"])
def test_learned_observations_ignore_the_oracle_arrays(presses, mlp_weights, unet_weights, kind):
    touches, sensor = _touches(presses)
    name = f"{kind}:{mlp_weights if kind == 'mlp-poisson' else unet_weights}"
    a = TactileObservations.from_touches(touches, sensor, name)
    b = TactileObservations.from_touches(_scrambled(touches), sensor, name)
    for field in ("depth", "mask", "normal", "points", "point_normals", "contact_point"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert a.perception == name
    if kind == "mlp-poisson":  # trained: it sees the presses
        assert len(a.points) > 1000
        oracle = TactileObservations.from_touches(touches, sensor, "oracle")
        assert not np.array_equal(
            oracle.depth, TactileObservations.from_touches(_scrambled(touches), sensor).depth)
        # perceived points lie near the true ball surface: within 0.2 mm of the oracle's depth
        both = a.mask & oracle.mask
        assert np.median(np.abs(a.depth[both] - oracle.depth[both])) < 2e-4


def test_learned_perception_needs_the_no_contact_frame(presses, mlp_weights):
    touches, sensor = _touches(presses)
    with pytest.raises(TactbenchError, match="no-contact frame"):
        TactileObservations.from_touches(replace(touches, no_contact=None), sensor,
                                         f"mlp-poisson:{mlp_weights}")
    with pytest.raises(TactbenchError, match="unknown perception 'orcale'"):
        TactileObservations.from_touches(touches, sensor, "orcale")
    with pytest.raises(TactbenchError, match="no unet weights"):
        TactileObservations.from_touches(touches, sensor, "unet:/nonexistent/unet.pt")


def test_unet_weights_without_an_integer_program_are_refused(presses, tmp_path):
    touches, sensor = _touches(presses)
    old = tmp_path / "old-unet.pt"
    torch.save({"kind": "unet", "sensor": "gelsight-mini", "net": UNetConfig().to_dict(),
                "state_dict": TactileUNet(UNetConfig()).state_dict()}, old)
    with pytest.raises(TactbenchError, match="no integer program.*retrain"):
        TactileObservations.from_touches(touches, sensor, f"unet:{old}")
