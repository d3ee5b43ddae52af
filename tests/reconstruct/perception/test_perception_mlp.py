"""mlp-poisson on synthetic ball presses: the MLP's gradients and the integrated cap."""

import numpy as np
import torch

from reconstruct.perception import load_perception
from reconstruct.perception.evaluate import touch_scores
from reconstruct.perception.mlp_poisson import block_gradients, block_integers
from reconstruct.perception.train_mlp import MASK_FRACTIONS
from tactbench.dataset import open_dataset


def _held_out(presses):
    with open_dataset(presses[1]) as ds:
        return ds.read(ds.object_ids[0]).touches, ds.sensor


def test_mlp_predicts_the_gradients_of_held_out_presses(presses, mlp_weights):
    touches, sensor = _held_out(presses)
    perception = load_perception(f"mlp-poisson:{mlp_weights}", sensor)
    pool = perception.config.pool
    errors, spread = [], []
    for k in range(len(touches)):
        inside = touches.mask[k][::pool, ::pool]
        q = block_integers(touches.rgb[k], touches.no_contact, pool)[inside]
        g = perception.program(torch.from_numpy(q.astype(np.float32)))
        truth = block_gradients(touches.gel[k], sensor["pixel_size"], pool)[inside]
        errors.append(np.sqrt(((g - truth) ** 2).sum(-1)).mean())
        spread.append(np.sqrt((truth**2).sum(-1)).mean())
    # measured: mean gradient error 0.04 against a mean slope of 0.34 inside the contacts
    assert np.mean(errors) < 0.25 * np.mean(spread)


def test_mlp_poisson_recovers_held_out_ball_presses(presses, mlp_weights):
    touches, sensor = _held_out(presses)
    s = touch_scores(f"mlp-poisson:{mlp_weights}", touches, sensor)
    # measured (6 presses of 0.5-2 mm): IoU 0.81-0.99 (mean 0.93), depth error 38-106 um
    # (mean 64), median normal error 3.7-4.4 deg
    assert s["iou"].mean() > 0.85
    assert np.nanmean(s["depth_mae_um"]) < 120
    assert np.nanmedian(s["normal_deg"]) < 6.0
    perception = load_perception(f"mlp-poisson:{mlp_weights}", sensor)
    assert perception.config.mask_fraction in MASK_FRACTIONS
