"""The tokenizer decoder's inference form (worker/tm2t/vq_fast.py) against the official layers: the same
function, to float32 rounding."""
import pytest
import torch
import torch.nn.functional as F

from worker.tm2t.vq import VQConfig, VQTokenizer
from worker.tm2t.vq_fast import FastDecoder, WinogradConv, upsample_conv3, upsample_taps


def official_decode(vq: VQTokenizer, ids: torch.Tensor) -> torch.Tensor:
    """VQDecoderV3.forward as released: codebook vectors, channels first, the layers one by one (nn.Upsample
    then Conv1d)."""
    z = vq.quantizer.get_codebook_entry(ids).permute(0, 2, 1)
    return vq.vq_decoder.main(z).permute(0, 2, 1)


def close(a, b, rel=1e-5):
    scale = b.abs().max().item()
    assert (a - b).abs().max().item() <= rel * scale, ((a - b).abs().max().item(), scale)


@pytest.mark.parametrize("steps", [1, 2, 3, 4, 5, 7, 8, 13])
def test_winograd_conv_equals_conv1d(steps):
    torch.manual_seed(steps)
    conv = torch.nn.Conv1d(24, 16, 3, 1, 1)
    x = torch.randn(3, 24, steps) * 3
    with torch.no_grad():
        got = WinogradConv(conv)(x.transpose(1, 2).contiguous()).transpose(1, 2)
        close(got, conv(x))


def test_upsample_conv3_equals_upsample_then_conv():
    torch.manual_seed(0)
    conv = torch.nn.Conv1d(6, 5, 3, 1, 1)
    x = torch.randn(2, 6, 7)
    with torch.no_grad():
        expected = conv(F.interpolate(x, scale_factor=2, mode="nearest"))
        got = upsample_conv3(x.transpose(1, 2), upsample_taps(conv), conv.bias).transpose(1, 2)
    close(got, expected)


CONFIGS = {
    "paper": VQConfig.paper(),
    "demo": VQConfig.demo(),
    "input conv": VQConfig(hidden=64, dim_code=32, n_codes=50, n_resblk=2),  # dim_code != hidden
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_decode_equals_the_official_layers(name):
    cfg = CONFIGS[name]
    torch.manual_seed(0)
    vq = VQTokenizer(cfg).eval()
    with torch.no_grad():
        for p in vq.vq_decoder.parameters():  # larger than the initialisation: activations of a trained model
            p.mul_(3)
        vq.quantizer.embedding.weight.normal_()
    for n in (1, 2, 6, 49):
        ids = torch.randint(0, cfg.n_codes, (2, n))
        close(vq.decode(ids), official_decode(vq, ids))


def test_rows_of_different_lengths_decode_as_alone_with_zeros_past_their_end():
    torch.manual_seed(2)
    vq = VQTokenizer(VQConfig.demo()).eval()
    ids = torch.randint(0, 256, (3, 11))
    lengths = torch.tensor([11, 6, 1])
    out = vq.decode(ids, lengths)
    for i, n in enumerate(lengths.tolist()):
        close(out[i, : 4 * n], official_decode(vq, ids[i: i + 1, :n])[0])
        assert torch.all(out[i, 4 * n:] == 0)


def test_changed_weights_are_seen():
    """The lookup tables and transformed filters are made again when a weight changes (training, loading)."""
    torch.manual_seed(3)
    vq = VQTokenizer(VQConfig.demo()).eval()
    ids = torch.randint(0, 256, (1, 5))
    first = FastDecoder.for_tokenizer(vq)
    assert FastDecoder.for_tokenizer(vq) is first  # made once per set of weights
    before = vq.decode(ids)
    with torch.no_grad():
        vq.vq_decoder.main[0].model[0].weight.mul_(2)
        vq.quantizer.embedding.weight.add_(0.1)
    assert FastDecoder.for_tokenizer(vq) is not first
    after = vq.decode(ids)
    assert not torch.allclose(before, after)
    close(after, official_decode(vq, ids))
    vq.load_state_dict(VQTokenizer(VQConfig.demo()).state_dict())
    close(vq.decode(ids), official_decode(vq, ids))


def test_pose_channels_are_carried_at_a_multiple_of_8_and_cut_at_the_end():
    """263 features run through the last two layers as 264 (a zero channel), and the output has 263."""
    torch.manual_seed(4)
    vq = VQTokenizer(VQConfig.paper()).eval()
    fast = FastDecoder.for_tokenizer(vq)
    upsample_widths = [step[1].shape[1] // 3 for step in fast.steps if step[0] == "upsample"]
    assert upsample_widths == [1024, 264]
    assert fast.steps[-1][0] == "conv" and fast.steps[-1][1].filters.shape == (6, 264, 264)
    ids = torch.randint(0, vq.cfg.n_codes, (2, 5))
    assert vq.decode(ids).shape == (2, 20, 263)
