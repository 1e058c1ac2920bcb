"""The encoder precision is chosen from the hardware, forced on request, or measured."""

from __future__ import annotations

import copy
import types
from pathlib import Path

import pytest
import torch
from test_models_registry import small_config

from dafoes_ros.errors import ModelError
from dafoes_ros.learning.inference import precision as prec
from dafoes_ros.learning.inference.precision import Precision, choose, detect, measure
from dafoes_ros.learning.models import ForceModel, build_model

BF16_CL = (torch.bfloat16, True)
FP32 = (torch.float32, False)


def tiny(name: str = 'cnn') -> ForceModel:
    torch.manual_seed(0)
    return build_model(small_config(name, vit_depth=1)).eval()


def path(p: Precision) -> tuple[torch.dtype, bool]:
    return p.dtype, p.channels_last


def encoder_dtype(model: ForceModel) -> torch.dtype:
    return next(model.encoder.parameters()).dtype


@pytest.fixture
def capabilities(monkeypatch: pytest.MonkeyPatch):
    """Set the CPU capabilities torch reports (torch.cpu.get_capabilities)."""

    def set_flags(*flags: str) -> None:
        caps = {'architecture': 'x86_64', 'avx2': True, 'avx512_bf16': False, 'amx_bf16': False}
        caps.update(dict.fromkeys(flags, True))
        read = lambda: types.MappingProxyType(caps)  # noqa: E731
        monkeypatch.setattr(torch.cpu, 'get_capabilities', read, raising=False)

    return set_flags


def test_describe_names_dtype_layout_and_reason() -> None:
    p = Precision(torch.float32, False, 'AVX2 CPU: no native bfloat16')
    assert str(p) == p.describe() == 'float32, contiguous (AVX2 CPU: no native bfloat16)'
    assert Precision(torch.bfloat16, True).describe() == 'bfloat16, channels-last'
    with pytest.raises(AttributeError):
        p.dtype = torch.float16  # type: ignore[misc]


def test_cpu_without_native_bf16_keeps_float32(capabilities) -> None:
    capabilities()
    got = detect('cpu', tiny('cnn'))
    assert path(got) == FP32
    assert 'no native bfloat16' in got.reason


@pytest.mark.parametrize('flag', ['avx512_bf16', 'amx_bf16'])
def test_cpu_with_native_bf16_takes_bf16_channels_last(capabilities, flag: str) -> None:
    capabilities(flag)
    got = detect('cpu', tiny('cnn'))
    assert path(got) == BF16_CL
    assert prec.NATIVE_BF16_FLAGS[flag] in got.reason


@pytest.mark.parametrize('isa', ['AVX2', 'avx512_core'])
def test_onednn_capped_below_bf16_keeps_float32(
    capabilities, monkeypatch: pytest.MonkeyPatch, isa: str
) -> None:
    capabilities('amx_bf16')
    monkeypatch.setenv('ONEDNN_MAX_CPU_ISA', isa)
    got = detect('cpu', tiny('cnn'))
    assert path(got) == FP32 and 'caps oneDNN below bfloat16' in got.reason
    monkeypatch.setenv('ONEDNN_MAX_CPU_ISA', 'AVX512_CORE_AMX')
    assert path(detect('cpu', tiny('cnn'))) == BF16_CL


def test_disabled_onednn_keeps_float32(capabilities, monkeypatch: pytest.MonkeyPatch) -> None:
    capabilities('avx512_bf16')
    monkeypatch.setattr(torch.backends.mkldnn, 'enabled', False)
    assert path(detect('cpu', tiny('cnn'))) == FP32


def test_vit_takes_bf16_contiguous_and_fc_float32(capabilities) -> None:
    capabilities('amx_bf16')
    assert path(detect('cpu', tiny('vit'))) == (torch.bfloat16, False)
    fc = detect('cpu', tiny('fc'))
    assert path(fc) == FP32 and 'no image encoder' in fc.reason


def test_features_fall_back_to_proc_cpuinfo(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delattr(torch.cpu, 'get_capabilities', raising=False)
    info = tmp_path / 'cpuinfo'
    info.write_text('processor\t: 0\nflags\t\t: fpu avx2 avx512f amx_bf16 amx_tile\n\nprocessor\t: 1\n')
    assert {'avx2', 'amx_bf16'} <= prec.cpu_features(info)
    assert prec.cpu_features(tmp_path / 'missing') == frozenset()
    monkeypatch.setattr(prec, 'CPUINFO', info)
    assert path(detect('cpu', tiny('cnn'))) == BF16_CL


def test_explicit_features_override_the_cpu() -> None:
    assert path(detect('cpu', tiny(), features={'avx2'})) == FP32
    assert path(detect('cpu', tiny(), features={'avx512_bf16'})) == BF16_CL


def test_auto_applies_the_detected_choice(capabilities) -> None:
    capabilities('avx512_bf16')
    model = tiny('cnn')
    got = choose(model, 'cpu', 'auto')
    assert path(got) == BF16_CL
    assert encoder_dtype(model) == torch.bfloat16 and model.channels_last
    got = choose(tiny('cnn'), 'cpu', 'auto', channels_last='false')
    assert path(got) == (torch.bfloat16, False) and 'layout forced' in got.reason


@pytest.mark.parametrize(
    ('requested', 'layout', 'expected'),
    [
        ('float32', 'auto', FP32),
        ('float32', True, (torch.float32, True)),
        ('bfloat16', 'auto', BF16_CL),
        ('BFloat16', 'false', (torch.bfloat16, False)),
        ('float16', 'auto', (torch.float16, True)),
    ],
)
def test_forced_choices_are_applied(requested: str, layout: object, expected: tuple) -> None:
    model = tiny('cnn')
    got = choose(model, 'cpu', requested, channels_last=layout)
    assert path(got) == expected
    assert 'forced' in got.reason
    assert encoder_dtype(model) == expected[0] and model.channels_last == expected[1]


@pytest.mark.parametrize('bad', ['fp8', 'half', '', 'bf16'])
def test_unknown_precision_names_the_valid_ones(bad: str) -> None:
    with pytest.raises(ModelError, match='valid: auto, measure, float32, bfloat16, float16'):
        choose(tiny(), 'cpu', bad)


def test_unknown_layout_names_the_valid_ones() -> None:
    with pytest.raises(ModelError, match=r'channels_last.*valid: auto, true, false'):
        choose(tiny(), 'cpu', 'float32', channels_last='sometimes')


@pytest.mark.skipif(torch.cuda.is_available(), reason='CUDA is available here')
def test_unavailable_cuda_is_refused() -> None:
    with pytest.raises(ModelError, match='CUDA is not available'):
        choose(tiny(), 'cuda', 'auto')


def refuse(dtype: torch.dtype):
    """A forward pre-hook that fails like a kernel missing for ``dtype``."""

    def hook(module: torch.nn.Module, args: tuple) -> None:
        if args[0].dtype == dtype:
            raise RuntimeError(f'"slow_conv2d_cpu" not implemented for {dtype}\nmore detail')

    return hook


def test_forced_choice_the_device_cannot_run_is_refused() -> None:
    model = tiny('cnn')
    before = copy.deepcopy(model.state_dict())
    model.encoder.register_forward_pre_hook(refuse(torch.float16))
    with pytest.raises(ModelError, match=r'float16, channels-last: the cnn encoder cannot run on cpu: .*not '
                                         r'implemented'):
        choose(model, 'cpu', 'float16')
    assert encoder_dtype(model) == torch.float32 and not model.channels_last
    for key, value in model.state_dict().items():
        torch.testing.assert_close(value, before[key], rtol=0, atol=0)


class Clock:
    """A fake clock that an encoder pass advances by a cost per (dtype, channels-last)."""

    def __init__(self, costs: dict[tuple[torch.dtype, bool], float]) -> None:
        self.now = 0.0
        self.costs = costs
        self.calls: list[tuple[torch.dtype, bool]] = []

        def hook(module: torch.nn.Module, args: tuple) -> None:  # a function: deepcopy keeps it
            x = args[0]
            key = (x.dtype, x.is_contiguous(memory_format=torch.channels_last) and not x.is_contiguous())
            self.calls.append(key)
            self.now += self.costs[key]

        self.hook = hook

    def __call__(self) -> float:
        return self.now


CANDIDATES = [Precision(), Precision(torch.bfloat16, True), Precision(torch.bfloat16, False)]


@pytest.mark.parametrize('fastest', [FP32, BF16_CL, (torch.bfloat16, False)])
def test_measure_picks_the_fastest_and_leaves_the_model_there(fastest: tuple) -> None:
    model = tiny('cnn')
    clock = Clock({key: 0.001 if key == fastest else 0.005 for key in (path(c) for c in CANDIDATES)})
    model.encoder.register_forward_pre_hook(clock.hook)
    got = measure(model, 'cpu', CANDIDATES, passes=3, warmup=1, timer=clock)
    assert path(got) == fastest
    assert encoder_dtype(model) == fastest[0] and model.channels_last == fastest[1]
    assert len(clock.calls) == len(CANDIDATES) * 4
    assert 'measured on cpu' in got.reason and '1.0 ms' in got.reason and '5.0 ms' in got.reason


def test_measure_skips_a_failing_candidate_and_refuses_when_none_runs() -> None:
    model = tiny('cnn')
    model.encoder.register_forward_pre_hook(refuse(torch.bfloat16))
    got = measure(model, 'cpu', CANDIDATES, passes=1, warmup=0)
    assert path(got) == FP32 and 'bfloat16 channels-last failed' in got.reason
    with pytest.raises(ModelError, match='no candidate precision runs on cpu'):
        measure(model, 'cpu', CANDIDATES[1:], passes=1, warmup=0)
    assert encoder_dtype(model) == torch.float32
    with pytest.raises(ModelError, match='passes must be >= 1'):
        measure(model, 'cpu', passes=0)


def test_measure_does_not_round_the_weights() -> None:
    model = tiny('cnn')
    before = copy.deepcopy(model.state_dict())
    clock = Clock({FP32: 0.001, BF16_CL: 0.01, (torch.bfloat16, False): 0.01})
    model.encoder.register_forward_pre_hook(clock.hook)
    assert path(measure(model, 'cpu', CANDIDATES, passes=1, timer=clock)) == FP32
    for key, value in model.state_dict().items():
        torch.testing.assert_close(value, before[key], rtol=0, atol=0)


def test_default_candidates_try_bf16_on_any_cpu(capabilities) -> None:
    capabilities()
    assert [path(c) for c in prec.default_candidates('cpu', tiny('cnn'))] == [FP32, BF16_CL]
    capabilities('avx512_bf16')
    got = [path(c) for c in prec.default_candidates('cpu', tiny('cnn'))]
    assert got == [FP32, BF16_CL, (torch.bfloat16, False)]
    vit = [path(c) for c in prec.default_candidates('cpu', tiny('vit'))]
    assert vit == [FP32, (torch.bfloat16, False), BF16_CL]


def test_choose_measure_times_the_forced_layout(capabilities) -> None:
    capabilities('amx_bf16')
    model = tiny('cnn')
    clock = Clock({FP32: 0.003, (torch.bfloat16, False): 0.001})
    model.encoder.register_forward_pre_hook(clock.hook)
    got = choose(model, 'cpu', 'measure', channels_last=False, passes=2)
    assert path(got) in (FP32, (torch.bfloat16, False))
    assert set(clock.calls) <= {FP32, (torch.bfloat16, False)}
    fc = tiny('fc')
    assert path(choose(fc, 'cpu', 'measure')) == FP32


def test_bf16_choice_stays_close_to_float32() -> None:
    model = tiny('cnn')
    reference = copy.deepcopy(model)
    g = torch.Generator().manual_seed(1)
    images = torch.randn(4, 1, 3, 32, 32, generator=g)
    states = torch.randn(4, 1, 54, generator=g)
    got = choose(model, 'cpu', 'bfloat16')
    with torch.inference_mode():
        expected = reference(images, states)
        out = model.decode(model.encode(images.to(got.dtype)).float(), states)
    assert out.dtype == torch.float32
    assert float((out - expected).norm() / expected.norm()) < 0.05
