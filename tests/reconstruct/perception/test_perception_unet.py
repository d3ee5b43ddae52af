"""The perception U-Net: output conventions, the losses, training that lowers them and resumes
bit for bit, and the weights file with its integer program."""

import numpy as np
import torch

from reconstruct.perception import load_perception
from reconstruct.perception.integer_unet import input_integers, run_program
from reconstruct.perception.train_unet import (
    MASK_LOGITS,
    UNetTrainConfig,
    choose_mask_logit,
    distillation_losses,
    load_touch_images,
    make_program,
    train_unet,
    unet_losses,
    write_weights,
)
from reconstruct.perception.unet import NETS, TactileUNet, UNetConfig, input_channels
from tactbench.dataset import open_dataset
from tactbench.errors import TactbenchError

SMALL = UNetConfig(pool=2, encoder=(8, 16, 16), decoder=(16, 8))


def test_output_channels_and_input():
    rgb = np.random.default_rng(0).integers(0, 256, (2, 48, 64, 3), dtype=np.uint8)
    frame = np.full((48, 64, 3), 100, np.uint8)
    x = input_channels(rgb, frame)
    assert x.shape == (2, 8, 48, 64)
    assert torch.allclose(x[:, 3:6], (torch.from_numpy(rgb).permute(0, 3, 1, 2).float() - 100)
                          / 64)
    assert x[:, 6].min() == -1 and x[:, 6].max() == 1  # column position
    out = TactileUNet(SMALL).eval()(x)
    assert out.shape == (2, 5, 48, 64)
    assert (out[:, 0] >= 0).all()  # height, mm
    assert torch.allclose(out[:, 1:4].norm(dim=1), torch.ones(2, 48, 64), atol=1e-5)


def test_losses_vanish_on_the_truth():
    h = torch.rand(1, 1, 8, 8)
    n = torch.nn.functional.normalize(torch.randn(1, 3, 8, 8), dim=1)
    m = (torch.rand(1, 1, 8, 8) > 0.5).float()
    out = torch.cat([h, n, (m - 0.5) * 200], 1)
    terms = unet_losses(out, h, n, m)
    assert terms["height"] == 0 and terms["normal"].abs() < 1e-6 and terms["mask"] < 1e-6


class _Stop(Exception):
    pass


def _stop_at(step: int):
    def progress(at: int, terms: dict) -> None:
        if at == step:
            raise _Stop

    return progress


def test_training_lowers_the_loss_and_resumes_exactly(presses, tmp_path):
    data = load_touch_images([presses[0]])
    config = UNetTrainConfig(net=SMALL, steps=60, batch=4, crop=64, checkpoint_every=20)
    full = train_unet(data, config, tmp_path / "full.ckpt")
    assert full["step"] == 60 and len(full["losses"]) == 3

    def total(t: dict) -> float:
        return config.loss_height * t["height"] + config.loss_normal * t["normal"] \
            + config.loss_mask * t["mask"]

    assert total(full["losses"][-1]) < 0.8 * total(full["losses"][0])
    ckpt = tmp_path / "resumed.ckpt"
    try:  # interrupted right after the checkpoint of step 20
        train_unet(data, config, ckpt, _stop_at(20))
    except _Stop:
        pass
    assert torch.load(ckpt, weights_only=False)["step"] == 20
    resumed = train_unet(data, config, ckpt)
    for key, value in full["state_dict"].items():
        assert torch.equal(value, resumed["state_dict"][key]), key
    assert resumed["losses"] == full["losses"]


def test_trained_weights_ship_with_their_program_and_a_chosen_threshold(presses, tmp_path):
    data = load_touch_images([presses[0]])
    config = UNetTrainConfig(net=SMALL, steps=20, batch=4, crop=64, checkpoint_every=20)
    payload = train_unet(data, config, tmp_path / "t.ckpt")
    program = make_program(payload, data)
    logit = choose_mask_logit(program, data)
    assert logit in MASK_LOGITS
    out = tmp_path / "mine.pt"
    write_weights(payload, program, "gelsight-mini", out, ["presses.h5"], logit)
    with open_dataset(presses[1]) as ds:
        touches, sensor = ds.read(ds.object_ids[0]).touches, ds.sensor
    perception = load_perception(f"unet:{out}", sensor)
    assert perception.mask_logit == logit
    # the loaded program perceives what the one made in memory does, bit for bit
    direct = run_program(program, input_integers(touches.rgb, touches.no_contact, SMALL.pool))
    assert np.array_equal(perception.raw(touches.rgb, touches.no_contact), direct)
    geo = perception(touches.rgb, touches.no_contact)
    assert geo.height.shape == touches.height.shape and (geo.height >= 0).all()
    assert np.allclose(np.linalg.norm(geo.normal, axis=-1), 1, atol=1e-4)


def test_distillation_distances_vanish_on_the_teacher_and_count_contact_normals_only():
    with torch.no_grad():
        out = TactileUNet(SMALL).eval()(torch.rand(2, 8, 32, 32))
    m = torch.zeros(2, 1, 32, 32)
    m[:, :, :8] = 1.0
    assert all(float(v) < 1e-6 for v in distillation_losses(out, out, m).values())
    other = out.clone()
    other[:, 1:4, 8:] = -other[:, 1:4, 8:]  # opposite normals where there is no contact
    other[:, :1] += 0.25
    kd = distillation_losses(out, other, m)
    assert float(kd["normal"]) < 1e-6 and abs(float(kd["height"]) - 0.25) < 1e-5
    other[:, 1:4, :8] = -out[:, 1:4, :8]  # and where there is: 1 - cos = 2
    assert abs(float(distillation_losses(out, other, m)["normal"]) - 2.0) < 1e-5


def test_distillation_pulls_the_student_to_the_teacher(presses, tmp_path):
    data = load_touch_images([presses[0]])
    base = UNetTrainConfig(net=SMALL, steps=20, batch=4, crop=64, checkpoint_every=20)
    teacher = train_unet(data, base, tmp_path / "teacher.ckpt")
    program = make_program(teacher, data)
    weights = tmp_path / "teacher.pt"
    write_weights(teacher, program, "gelsight-mini", weights, ["presses.h5"], 0.0)
    student = UNetConfig(pool=2, encoder=(4, 8, 8), decoder=(8,), heads=(5,))
    config = UNetTrainConfig(net=student, steps=40, batch=4, crop=64, checkpoint_every=20,
                             distil_from=str(weights))
    payload = train_unet(data, config, tmp_path / "student.ckpt")
    first, last = payload["losses"][0], payload["losses"][-1]
    assert {"distil_height", "distil_normal", "distil_mask"} <= set(last)
    assert last["distil_height"] < first["distil_height"]
    with_other_teacher = UNetTrainConfig(**{**config.__dict__, "distil_from": "other.pt"})
    try:
        train_unet(data, with_other_teacher, tmp_path / "student.ckpt")
    except TactbenchError as err:
        assert "other settings" in str(err) or "teacher" in str(err)
    else:
        raise AssertionError("a checkpoint of another teacher was resumed")


def test_training_profiles():
    fast = UNetTrainConfig.profile("fast")
    assert fast.net == NETS["fast"] and fast.net.heads == (5,) and fast.steps == 5000
    assert UNetTrainConfig.profile("wide").net == NETS["wide"] == UNetConfig()
    try:
        UNetTrainConfig.profile("huge")
    except TactbenchError as err:
        assert "wide, fast" in str(err)
    else:
        raise AssertionError("an unknown profile was accepted")
