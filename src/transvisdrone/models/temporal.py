"""Video-Swin temporal blocks applied per detection level (paper Sec. III-C).

Tokens are feature-map cells of all T frames (patch size 1). Each block is `depth` Swin layers
(torchvision's `SwinTransformerBlock`), alternating W-MSA and SW-MSA. The attention layer reuses
torchvision's `ShiftedWindowAttention3d` parameters (qkv, proj, trainable 3-D relative position
bias) and replaces its forward by `window_attention_3d`, which adds the `causal` mask and runs
`scaled_dot_product_attention`; for `causal=False` it equals torchvision's function (tested).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models.swin_transformer import SwinTransformerBlock
from torchvision.models.video.swin_transformer import ShiftedWindowAttention3d

from ..config import TemporalConfig


def _region_ids(size: int, window: int, shift: int) -> torch.Tensor:
    """Per position along one axis, which of the (up to 3) shifted-window regions it belongs to."""
    ids = torch.zeros(size, dtype=torch.long)
    if shift > 0:
        ids[size - window:size - shift] = 1
        ids[size - shift:] = 2
    return ids


@dataclass(frozen=True)
class WindowGeometry:
    """Effective windows of one Swin layer at one feature-map size (`window_geometry`).

    Attributes:
        size: (T, H, W) of the input.
        window: (T, Wh, Ww); a window dimension shrinks to the input where the input is smaller.
        shift: (0, Sh, Sw) cyclic shift; zero where the window covers the whole axis.
        padded: (T, Hp, Wp), H and W zero-padded to window multiples.
    """

    size: tuple[int, int, int]
    window: tuple[int, int, int]
    shift: tuple[int, int, int]
    padded: tuple[int, int, int]

    @property
    def grid(self) -> tuple[int, int]:
        """Windows along H and W."""
        return self.padded[1] // self.window[1], self.padded[2] // self.window[2]

    @property
    def cells(self) -> int:
        """Cells of one frame in one window, n = Wh*Ww."""
        return self.window[1] * self.window[2]


def window_geometry(window_size: tuple[int, int, int], shift_size: tuple[int, int, int],
                    size: tuple[int, int, int]) -> WindowGeometry:
    """The windows of a (shifted) 3-D window attention over a (T, H, W) `size` input: a window
    dimension shrinks to the input where the input is smaller (and its shift drops to 0), and the
    input is zero-padded to window multiples."""
    window, shift = list(window_size), list(shift_size)
    for i, s in enumerate(size):
        if s <= window[i]:
            window[i], shift[i] = s, 0
    padded = tuple(s + (window[i] - s % window[i]) % window[i] for i, s in enumerate(size))
    return WindowGeometry(tuple(size), tuple(window), tuple(shift), padded)


def window_mask(padded: tuple[int, int, int], window: tuple[int, int, int], shift: tuple[int, int, int],
                 causal: bool, device: torch.device, dtype: torch.dtype) -> torch.Tensor | None:
    """Additive mask for every window, [nW, N, N] with N = Wt*Wh*Ww, or None when nothing is masked.

    Tokens from different regions of a cyclically shifted map may not attend to each other
    (as in Swin); with `causal`, a token may not attend to tokens of later frames.
    """
    if sum(shift) == 0 and not causal:
        return None
    t, h, w = padded
    wt, wh, ww = window
    region = (_region_ids(t, wt, shift[0])[:, None, None] * 9 + _region_ids(h, wh, shift[1])[None, :, None] * 3
              + _region_ids(w, ww, shift[2])[None, None, :])  # T,H,W
    region = region.view(t // wt, wt, h // wh, wh, w // ww, ww).permute(0, 2, 4, 1, 3, 5).reshape(-1, wt * wh * ww)
    # -100 between shifted regions as in Swin (torchvision), -inf towards later frames
    mask = (region[:, :, None] != region[:, None, :]).to(dtype) * -100.0  # nW,N,N
    if causal:
        frame = torch.arange(wt).repeat_interleave(wh * ww)  # N: frame of each token inside a window
        mask.masked_fill_(frame[None, None, :] > frame[None, :, None], float("-inf"))
    return mask.to(device)


def window_attention_3d(x: torch.Tensor, attn: ShiftedWindowAttention3d, causal: bool = False) -> torch.Tensor:
    """Multi-head self-attention inside (shifted) 3-D windows with relative position bias.

    Args:
        x: Tokens, Tensor[B, T, H, W, C].
        attn: Holds `qkv`, `proj`, the relative position bias and `window_size`/`shift_size`;
            the window shrinks to the input where the input is smaller (and its shift drops to 0).
        causal: Mask attention from a frame to later frames.

    Returns:
        Tensor[B, T, H, W, C].
    """
    b, t, h, w, c = x.shape
    geo = window_geometry(attn.window_size, attn.shift_size, (t, h, w))
    window, shift, (tp, hp, wp) = geo.window, geo.shift, geo.padded
    x = F.pad(x, (0, 0, 0, wp - w, 0, hp - h, 0, tp - t))  # zero-pad to window multiples
    if sum(shift) > 0:
        x = torch.roll(x, shifts=(-shift[0], -shift[1], -shift[2]), dims=(1, 2, 3))
    nt, nh, nw = tp // window[0], hp // window[1], wp // window[2]
    n = window[0] * window[1] * window[2]
    # B,T,H,W,C -> B*nW, N, C
    x = x.view(b, nt, window[0], nh, window[1], nw, window[2], c).permute(0, 1, 3, 5, 2, 4, 6, 7).reshape(-1, n, c)
    heads = attn.num_heads
    # B*nW,N,3C -> 3, B, nW, heads, N, C/heads
    qkv = attn.qkv(x).reshape(b, nt * nh * nw, n, 3, heads, c // heads).permute(3, 0, 1, 4, 2, 5)
    bias = attn.get_relative_position_bias(list(window)).to(x.dtype)  # 1,heads,N,N
    mask = window_mask(geo.padded, window, shift, causal, x.device, x.dtype)
    if mask is not None:
        bias = bias + mask[:, None]  # nW,heads,N,N, broadcast over B
    dropout = attn.attention_dropout if attn.training else 0.0
    y = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2], attn_mask=bias, dropout_p=dropout)
    y = y.transpose(2, 3).reshape(-1, n, c)  # B,nW,heads,N,C/h -> B*nW,N,C
    y = attn.proj(y)
    y = F.dropout(y, p=attn.dropout, training=attn.training)
    # B*nW,N,C -> B,T,H,W,C
    y = y.view(b, nt, nh, nw, window[0], window[1], window[2], c).permute(0, 1, 4, 2, 5, 3, 6, 7)
    y = y.reshape(b, tp, hp, wp, c)
    if sum(shift) > 0:
        y = torch.roll(y, shifts=tuple(shift), dims=(1, 2, 3))
    return y[:, :t, :h, :w].contiguous()


class ClipWindowAttention(ShiftedWindowAttention3d):
    """torchvision's 3-D shifted-window attention with a `causal` option (see `window_attention_3d`)."""

    def __init__(self, dim: int, window_size: list[int], shift_size: list[int], num_heads: int,
                 attention_dropout: float = 0.0, dropout: float = 0.0, causal: bool = False) -> None:
        super().__init__(dim, window_size, shift_size, num_heads, qkv_bias=True, proj_bias=True,
                         attention_dropout=attention_dropout, dropout=dropout)
        self.causal = causal

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return window_attention_3d(x, self, self.causal)


class TemporalBlock(nn.Module):
    """`depth` Swin layers over the features of one level, mixing the T frames of each clip.

    Args:
        channels: The level's channel count C.
        num_frames: Clip length T.
        cfg: Window, shift, depth, heads, drop path, causal mask and optional reduced width.
    """

    def __init__(self, channels: int, num_frames: int, cfg: TemporalConfig) -> None:
        super().__init__()
        self.num_frames = num_frames
        dim = cfg.temporal_dim or channels
        self.proj_in = nn.Linear(channels, dim) if cfg.temporal_dim else None
        self.proj_out = nn.Linear(dim, channels) if cfg.temporal_dim else None
        window = [cfg.window_size[0] or num_frames, cfg.window_size[1], cfg.window_size[2]]
        no_shift = [0, 0, 0]
        attn_layer = partial(ClipWindowAttention, causal=cfg.causal)
        self.layers = nn.Sequential(*(
            SwinTransformerBlock(dim, max(1, dim // cfg.head_dim), window,
                                 no_shift if i % 2 == 0 else list(cfg.shift_size), mlp_ratio=cfg.mlp_ratio,
                                 stochastic_depth_prob=cfg.drop_path, attn_layer=attn_layer)
            for i in range(cfg.depth)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Tensor[B*T, C, H, W] -> Tensor[B*T, C, H, W] (frames of one clip adjacent)."""
        bt, c, h, w = x.shape
        tokens = x.view(bt // self.num_frames, self.num_frames, c, h, w).permute(0, 1, 3, 4, 2)  # B,T,H,W,C
        if self.proj_in is None:
            tokens = self.layers(tokens)
        else:
            tokens = tokens + self.proj_out(self.layers(self.proj_in(tokens)))
        return tokens.permute(0, 1, 4, 2, 3).reshape(bt, c, h, w)
