"""The streaming estimator equals the batch forward on the same window, and refuses bad input."""

from __future__ import annotations

import pytest
import torch
from test_models_registry import small_config

from dafoes_ros.errors import ModelError
from dafoes_ros.learning.inference.streaming import StreamingEstimator
from dafoes_ros.learning.models import build_model, list_models


def trained_like(name: str) -> torch.nn.Module:
    torch.manual_seed(3)
    config = small_config(name, vit_depth=1)
    model = build_model(config)
    model.train()
    t = config.window
    images = torch.randn(4, t, 3, 32, 32) if config.uses_images else None
    model(images, torch.randn(4, t, 54))  # non-default batch-norm statistics
    return model.eval()


@pytest.mark.parametrize('name', list_models())
def test_streaming_equals_batch_forward(name: str) -> None:
    model = trained_like(name)
    config = model.config
    estimator = StreamingEstimator(model)
    g = torch.Generator().manual_seed(7)
    frames = torch.randn(8, 3, 32, 32, generator=g)
    window = config.window
    slots_img: list[torch.Tensor] = []
    slots_state: list[torch.Tensor] = []
    checked = 0
    for i, frame in enumerate(frames):
        for k in range(3):  # one state with the frame, then two state-only updates (200 Hz vs 30 Hz)
            state = torch.randn(54, generator=g)
            out = estimator.step(frame if k == 0 else None, state)
            if k == 0:  # a slot keeps the state paired with its frame; the newest takes the current
                slots_img.append(frame)
                slots_state.append(state)
            if config.uses_images and i + 1 < window:
                assert out is None
                assert not estimator.ready
                continue
            imgs = torch.stack(slots_img[-window:])[None] if config.uses_images else None
            states = torch.stack([*slots_state[-window:-1], state] if window > 1 else [state])[None]
            with torch.no_grad():
                expected = model(imgs, states)[0]
            assert out is not None and out.shape == (3,)
            torch.testing.assert_close(out, expected, atol=1e-5, rtol=1e-5)
            checked += 1
    assert checked >= 3 * (len(frames) - window + 1)


def test_each_frame_is_encoded_once() -> None:
    model = trained_like('rcnn')
    calls = []
    model.encoder.register_forward_hook(lambda mod, inp, out: calls.append(inp[0].shape[0]))
    estimator = StreamingEstimator(model)
    for i in range(7):
        estimator.step(torch.zeros(3, 32, 32) if i % 2 == 0 else None, torch.zeros(54))
    assert calls == [1, 1, 1, 1]


def test_reset_forgets_the_window() -> None:
    estimator = StreamingEstimator(trained_like('rvit'))
    for _ in range(5):
        estimator.step(torch.zeros(3, 32, 32), torch.zeros(54))
    assert estimator.ready
    estimator.reset()
    assert not estimator.ready
    assert estimator.step(None, torch.zeros(54)) is None


@pytest.mark.parametrize(
    ('image', 'state', 'message'),
    [
        (torch.zeros(3, 48, 48), torch.zeros(54), r'image must have shape \[3, 32, 32\], got \[3, 48, 48\]'),
        (torch.zeros(32, 32, 3), torch.zeros(54), r'image must have shape \[3, 32, 32\]'),
        (torch.zeros(3, 32, 32), torch.zeros(26), r'state must have shape \[54\], got \[26\]'),
        (torch.full((3, 32, 32), float('nan')), torch.zeros(54), 'image holds NaN'),
        (torch.zeros(3, 32, 32), torch.tensor([float('nan')] * 54), 'state holds NaN'),
    ],
)
def test_bad_input_is_a_clear_error(image: torch.Tensor, state: torch.Tensor, message: str) -> None:
    estimator = StreamingEstimator(trained_like('vit'))
    with pytest.raises(ModelError, match=message):
        estimator.step(image, state)


@pytest.mark.parametrize('name', ['rcnn', 'rvit'])
def test_bfloat16_channels_last_encoder_stays_close(name: str) -> None:
    reference = StreamingEstimator(trained_like(name))
    fast = StreamingEstimator(trained_like(name), encoder_dtype=torch.bfloat16, channels_last=True)
    g = torch.Generator().manual_seed(11)
    for _ in range(6):
        frame, state = torch.randn(3, 32, 32, generator=g), torch.randn(54, generator=g)
        a, b = reference.step(frame, state), fast.step(frame, state)
    assert b is not None and b.dtype == torch.float32
    assert float((a - b).norm() / a.norm()) < 0.05
    assert not torch.equal(a, b)  # the encoder really ran in bfloat16
