"""The paper-sized models have the official parameter counts, state_dict keys and shapes
(docs/tm2t-reference.md §3–5), and the small pieces behave as the official code."""
import math

import pytest
import torch

from worker.tm2t.motion2text import MotionToText, MotionToTextConfig, sinusoid_table
from worker.tm2t.text2motion import TextToMotion, TextToMotionConfig
from worker.tm2t.text2motion_transformer import TextToMotionTransformer, TextToMotionTransformerConfig
from worker.tm2t.vq import VQConfig, VQTokenizer, upsample_conv


def n_params(module):
    return sum(p.numel() for p in module.parameters())


def shapes(module):
    return {k: tuple(v.shape) for k, v in module.state_dict().items()}


# --- VQ tokenizer -----------------------------------------------------------------------------------------

def _resblock(prefix, c):
    return {f"{prefix}.model.0.weight": (c, c, 3), f"{prefix}.model.0.bias": (c,),
            f"{prefix}.model.2.weight": (c, c, 3), f"{prefix}.model.2.bias": (c,)}


@pytest.mark.parametrize("dataset, dim", [("t2m", 263), ("kit", 251)])
def test_vq_paper_keys_and_shapes(dataset, dim):
    vq = VQTokenizer(VQConfig.paper(dataset))
    enc = {"main.0.weight": (1024, dim - 4, 4), "main.0.bias": (1024,), **_resblock("main.2", 1024),
           "main.3.weight": (1024, 1024, 4), "main.3.bias": (1024,), **_resblock("main.5", 1024)}
    dec = {**_resblock("main.0", 1024), **_resblock("main.1", 1024), **_resblock("main.2", 1024),
           "main.4.weight": (1024, 1024, 3), "main.4.bias": (1024,), "main.7.weight": (dim, 1024, 3),
           "main.7.bias": (dim,), "main.9.weight": (dim, dim, 3), "main.9.bias": (dim,)}
    assert shapes(vq.vq_encoder) == enc
    assert shapes(vq.quantizer) == {"embedding.weight": (1024, 1024)}
    assert shapes(vq.vq_decoder) == dec
    assert len(enc) == 12 and len(dec) == 18
    if dataset == "t2m":
        assert n_params(vq.vq_encoder) == 17_844_224  # 17.84M
        assert n_params(vq.vq_decoder) == 23_043_233  # 23.04M


def test_vq_shapes_codes_and_contacts_ignored():
    torch.manual_seed(0)
    vq = VQTokenizer(VQConfig.demo()).eval()
    x = torch.randn(2, 40, 263)
    recon, loss, ids = vq(x)
    assert recon.shape == (2, 40, 263) and ids.shape == (2, 10) and loss.ndim == 0
    y = x.clone()
    y[..., -4:] = 5.0  # the encoder never sees the contacts
    assert torch.equal(vq.encode(x), vq.encode(y))
    assert vq.decode(ids).shape == (2, 40, 263)
    cfg = vq.cfg
    assert (cfg.sos, cfg.eos, cfg.pad, cfg.vocab_size) == (256, 257, 258, 259)
    assert VQConfig.paper().sos == 1024 and VQConfig.paper().vocab_size == 1027


def test_quantizer_nearest_code_straight_through_and_commitment():
    torch.manual_seed(0)
    vq = VQTokenizer(VQConfig(hidden=8, dim_code=4, n_codes=5, n_resblk=1))
    q = vq.quantizer
    z = torch.randn(3, 7, 4, requires_grad=True)
    loss, z_q, ids = q(z)
    d = ((z.detach()[..., None, :] - q.embedding.weight.detach()) ** 2).sum(-1)
    assert torch.equal(ids, d.argmin(-1))
    assert torch.allclose(z_q, q.embedding.weight[ids])
    mse = ((q.embedding.weight[ids] - z) ** 2).mean()
    assert torch.allclose(loss, (1 + q.beta) * mse)  # codebook term + beta=1 commitment term
    z_q.sum().backward()
    assert torch.allclose(z.grad, torch.ones_like(z))  # straight-through
    assert q.beta == 1.0 and VQConfig.paper().beta == 1.0


def test_upsample_conv_equals_upsample_then_conv():
    torch.manual_seed(0)
    conv = torch.nn.Conv1d(6, 5, 3, 1, 1)
    x = torch.randn(2, 6, 7)
    expected = conv(torch.nn.functional.interpolate(x, scale_factor=2, mode="nearest"))
    assert torch.allclose(upsample_conv(x, conv), expected, atol=1e-6)


def test_vq_batched_with_lengths_equals_alone():
    torch.manual_seed(1)
    vq = VQTokenizer(VQConfig.demo()).eval()
    lengths = [40, 24, 8]
    clips = [torch.randn(1, n, 263) for n in lengths]
    batch = torch.zeros(3, 40, 263)
    for i, c in enumerate(clips):
        batch[i, : lengths[i]] = c[0]
    batch[1:, 30:] = 7.0  # whatever sits past a clip's end must not matter
    ids = vq.encode(batch, torch.tensor(lengths))
    for i, c in enumerate(clips):
        assert torch.equal(ids[i, : lengths[i] // 4], vq.encode(c)[0])
    tok = [vq.encode(c)[0] for c in clips]
    padded = torch.zeros(3, 10, dtype=torch.long)
    for i, t in enumerate(tok):
        padded[i, : len(t)] = t
    out = vq.decode(padded, torch.tensor([len(t) for t in tok]))
    for i, t in enumerate(tok):
        alone = vq.decode(t[None])[0]
        assert torch.allclose(out[i, : len(alone)], alone, atol=1e-5)
        assert torch.all(out[i, len(alone):] == 0)


# --- motion2text ------------------------------------------------------------------------------------------

def _mha(prefix):
    out = {}
    for w in ("w_qs", "w_ks", "w_vs", "fc"):
        out[f"{prefix}.{w}.weight"], out[f"{prefix}.{w}.bias"] = (512, 512), (512,)
    out[f"{prefix}.layer_norm.weight"] = out[f"{prefix}.layer_norm.bias"] = (512,)
    return out


def _ffn(prefix):
    return {f"{prefix}.w_1.weight": (2048, 512), f"{prefix}.w_1.bias": (2048,), f"{prefix}.w_2.weight": (512, 2048),
            f"{prefix}.w_2.bias": (512,), f"{prefix}.layer_norm.weight": (512,), f"{prefix}.layer_norm.bias": (512,)}


def expected_transformer_keys(n_enc, n_dec, src, trg, src_pos, trg_pos, src_emb_key, src_emb_shape):
    keys = {src_emb_key: src_emb_shape, "encoder.position_enc.positional_encoding": (src_pos, 512)}
    for i in range(n_enc):
        keys |= _mha(f"encoder.layer_stack.{i}.slf_attn") | _ffn(f"encoder.layer_stack.{i}.pos_ffn")
    keys |= {"decoder.trg_word_emb.weight": (trg, 512), "decoder.position_enc.positional_encoding": (trg_pos, 512)}
    for i in range(n_dec):
        keys |= (_mha(f"decoder.layer_stack.{i}.slf_attn") | _mha(f"decoder.layer_stack.{i}.enc_attn")
                 | _ffn(f"decoder.layer_stack.{i}.pos_ffn"))
    keys["trg_word_prj.weight"] = (trg, 512)
    return keys


def test_motion2text_paper_counts_keys_shapes():
    m = MotionToText(MotionToTextConfig.paper())
    assert n_params(m) == 32_101_888
    assert len(m.state_dict()) == 173
    assert shapes(m) == expected_transformer_keys(4, 4, 1027, 4200, 100, 50, "encoder.src_word_emb.weight",
                                                  (1027, 512))
    assert m.trg_word_prj.weight is m.decoder.trg_word_emb.weight  # tied; both keys are saved
    assert m.encoder.src_word_emb.padding_idx == 1026 and m.decoder.trg_word_emb.padding_idx == 4199


def test_motion2text_kit_has_three_layers():
    m = MotionToText(MotionToTextConfig.paper("kit"))
    assert shapes(m) == expected_transformer_keys(3, 3, 1027, 4200, 100, 50, "encoder.src_word_emb.weight",
                                                  (1027, 512))
    assert len(m.state_dict()) == 131


def test_attention_is_the_official_computation():
    """jadore801120 MultiHeadAttention as TM2T has it: biased projections, q/√d_k·kᵀ, masked_fill(-1e9),
    softmax, ·v, fc, + residual, LayerNorm(eps 1e-6)."""
    torch.manual_seed(0)
    mha = MotionToText(MotionToTextConfig.demo()).decoder.layer_stack[0].enc_attn.eval()
    q, kv = torch.randn(3, 5, 128), torch.randn(3, 7, 128)
    mask = torch.ones(3, 1, 7, dtype=torch.bool)
    mask[1, :, 4:] = False
    mask[2, :, 1:] = False
    n, d = mha.n_head, mha.d_k

    def split(x, w):
        return w(x).view(x.shape[0], x.shape[1], n, d).transpose(1, 2)

    attn = torch.matmul(split(q, mha.w_qs) / d ** 0.5, split(kv, mha.w_ks).transpose(2, 3))
    attn = torch.softmax(attn.masked_fill(mask.unsqueeze(1) == 0, -1e9), dim=-1)
    out = torch.matmul(attn, split(kv, mha.w_vs)).transpose(1, 2).contiguous().view(3, 5, -1)
    expected = torch.nn.functional.layer_norm(mha.fc(out) + q, (128,), mha.layer_norm.weight, mha.layer_norm.bias,
                                              eps=1e-6)
    assert torch.allclose(mha(q, kv, mask), expected, atol=1e-5)


def test_sinusoid_table_official_formula():
    pe = sinusoid_table(100, 512)
    pos, i = 37, 5
    angle = pos / 10000 ** (2 * i / 512)
    assert pe[pos, 2 * i].item() == pytest.approx(math.sin(angle), abs=1e-6)
    assert pe[pos, 2 * i + 1].item() == pytest.approx(math.cos(angle), abs=1e-6)
    assert "encoder.position_enc.positional_encoding" in MotionToText(MotionToTextConfig.demo()).state_dict()


def test_motion2text_official_masks_and_post_ln():
    torch.manual_seed(0)
    m = MotionToText(MotionToTextConfig.demo(n_words=30)).eval()
    cfg = m.cfg
    src = torch.tensor([[cfg.n_codes, 3, 4, cfg.n_codes + 1, cfg.src_pad, cfg.src_pad]])
    trg = torch.tensor([[0, 5, 6, cfg.trg_pad]])
    out = m(src, trg)
    # pads in the source are not attended: changing the pad run length changes nothing
    longer = torch.cat([src, torch.full((1, 3), cfg.src_pad)], 1)
    assert torch.allclose(m(longer, trg), out, atol=1e-5)
    # the future is masked: logits at position 1 do not depend on the word at position 2
    other = trg.clone()
    other[0, 2] = 9
    assert torch.allclose(m(src, other)[:, :2], out[:, :2], atol=1e-6)
    # post-LN: every layer ends with a LayerNorm of eps 1e-6
    assert m.decoder.layer_stack[0].pos_ffn.layer_norm.eps == 1e-6


# --- text2motion ------------------------------------------------------------------------------------------

def test_text2motion_seq2seq_paper_counts_keys_shapes():
    m = TextToMotion(TextToMotionConfig.paper())
    gru = {}
    for suffix in ("", "_reverse"):
        gru |= {f"text_encoder.gru.weight_ih_l0{suffix}": (1536, 512), f"text_encoder.gru.weight_hh_l0{suffix}":
                (1536, 512), f"text_encoder.gru.bias_ih_l0{suffix}": (1536,),
                f"text_encoder.gru.bias_hh_l0{suffix}": (1536,)}
    d = "motion_decoder_step"
    expected = {
        "text_encoder.hidden": (2, 1, 512), "text_encoder.input_emb.weight": (512, 300),
        "text_encoder.input_emb.bias": (512,), **gru,
        f"{d}.input_emb.weight": (1027, 1024), f"{d}.z2init.weight": (1024, 1024), f"{d}.z2init.bias": (1024,),
        f"{d}.gru.0.weight_ih": (3072, 1024), f"{d}.gru.0.weight_hh": (3072, 1024), f"{d}.gru.0.bias_ih": (3072,),
        f"{d}.gru.0.bias_hh": (3072,), f"{d}.att_layer.W_q.weight": (1024, 1024), f"{d}.att_layer.W_q.bias": (1024,),
        f"{d}.att_layer.W_k.weight": (1024, 1024), f"{d}.att_layer.W_v.weight": (1024, 1024),
        f"{d}.att_layer.W_v.bias": (1024,), f"{d}.att_linear.0.weight": (1024, 2048), f"{d}.att_linear.0.bias": (1024,),
        f"{d}.att_linear.1.weight": (1024,), f"{d}.att_linear.1.bias": (1024,), f"{d}.trg_word_prj.weight": (1027, 1024),
    }
    assert shapes(m) == expected
    assert n_params(m) == 16_953_856 and len(expected) == 28
    assert m.motion_decoder_step.trg_word_prj.weight is m.motion_decoder_step.input_emb.weight


def test_text2motion_transformer_paper_keys():
    m = TextToMotionTransformer(TextToMotionTransformerConfig.paper())
    assert shapes(m) == expected_transformer_keys(3, 3, 300, 1027, 50, 100, "encoder.emb.weight", (512, 300))
    assert m.trg_word_prj.weight is m.decoder.trg_word_emb.weight


def _plain_bigru(enc, embs, lens):
    """The text encoder's GRU run on each caption alone, without any flip."""
    outs = []
    for e, n in zip(embs, lens):
        seq, _ = enc.gru(enc.input_emb(e[None, :n]), enc.hidden)
        outs.append(seq[0])
    return outs


def test_backward_gru_outputs_reversed_with_official_quirks_only():
    torch.manual_seed(0)
    embs, lens = torch.randn(3, 6, 300), torch.tensor([6, 3, 4])
    for quirks in (True, False):
        m = TextToMotion(TextToMotionConfig(n_codes=16, dim_txt_hid=16, dim_mot_hid=32,
                                            official_quirks=quirks)).eval()
        with torch.no_grad():
            seq, _ = m.text_encoder(embs, lens)
            plain = _plain_bigru(m.text_encoder, embs, lens)
        h = 16
        for i, n in enumerate(lens.tolist()):
            assert torch.allclose(seq[i, :n, :h], plain[i][:, :h], atol=1e-6)
            back = plain[i][:, h:].flip(0) if quirks else plain[i][:, h:]
            assert torch.allclose(seq[i, :n, h:], back, atol=1e-6)
            assert torch.all(seq[i, n:] == 0)


def test_seq2seq_training_attention_sees_padding_with_quirks_inference_never():
    torch.manual_seed(0)
    cfg = TextToMotionConfig(n_codes=16, dim_txt_hid=8, dim_mot_hid=16)
    m = TextToMotion(cfg).eval()
    embs, lens = torch.randn(2, 5, 300), torch.tensor([5, 2])
    tokens = torch.tensor([[16, 3, 4], [16, 5, 6]])
    with torch.no_grad():
        alone = m(embs[1:, :2], lens[1:], tokens[1:])
        batched = m(embs, lens, tokens)  # official training: padded steps enter the softmax
        assert not torch.allclose(batched[1], alone[0], atol=1e-4)
        state = m.start(embs, lens)  # inference: masked, as if alone
        steps = torch.stack([m.step(tokens[:, t], state) for t in range(3)], 1)
        assert torch.allclose(steps[1], alone[0], atol=1e-5)
        assert torch.allclose(steps[0], batched[0], atol=1e-5)
