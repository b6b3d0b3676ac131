"""Video-Swin temporal layers computed for the newest frame of a clip (streaming).

The clip model (`models.temporal`) runs every Swin layer for all T frames. For the newest
frame's output only, the last layer needs the queries of the newest frame (keys and values still
come from all T frames), and with it only the newest frame's projection and MLP. Earlier layers
must still run for all T frames: without `causal` an old frame's output depends on the newest
frame, and with `causal` it depends on where the clip starts. This module holds those pieces as
pure functions, shared by the streaming engine (with its caches) and the exported ONNX part.

Tokens are kept in each layer's window order, Tensor[S, P, F, C]: S streams (or clips), P = nW*n
window cells of one frame (n = Wh*Ww cells in each of nW windows, padding included), F frames
inner. Padding, the cyclic shift and the window split then are one gather (`relayout`) instead
of pad + roll + permute, and a window's tokens (cell-major, frame-minor) are contiguous for
attention; the relative position bias and masks are permuted to that token order. The temporal
window must cover all T frames (the default, `window_size[0] = 0`), so each window holds all T.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from ..errors import ConfigError
from .temporal import TemporalBlock, WindowGeometry, window_geometry, window_mask


def newest_frame_geometry(attn: nn.Module, num_frames: int, height: int, width: int) -> WindowGeometry:
    """The windows `window_attention_3d` uses for a [*, T, H, W, C] input to `attn`, checked to hold
    the whole clip.

    Raises:
        ConfigError: The temporal window is shorter than the clip, so the newest frame is not the
            last slot of every window and its tokens cannot be computed alone.
    """
    if attn.window_size[0] < num_frames:
        raise ConfigError(f"streaming needs the temporal window to cover the whole clip (window_size[0] = 0 "
                          f"or >= num_frames = {num_frames}), got {attn.window_size[0]}; use Detector.predict "
                          f"for this model")
    return window_geometry(attn.window_size, attn.shift_size, (num_frames, height, width))


@dataclass(frozen=True)
class Layout:
    """Which feature-map cell each position of a token order holds.

    Attributes:
        cells: Tensor[P] flat cell index h*W + w at each position, -1 for padding.
        valid: Tensor[P, 1, 1], 0 at padding and 1 elsewhere; None without padding.
        windows: nW, windows of n = P // nW consecutive positions (1 for the plain frame order).
    """

    cells: torch.Tensor
    valid: torch.Tensor | None
    windows: int


def frame_layout(height: int, width: int, device: torch.device) -> Layout:
    """Row-major cells of a frame, as a feature map flattens."""
    return Layout(torch.arange(height * width, device=device), None, 1)


def window_layout(geo: WindowGeometry, device: torch.device, dtype: torch.dtype) -> Layout:
    """Cells in the order of `geo`'s (shifted) windows, window-major, padding included."""
    _, h, w = geo.size
    _, hp, wp = geo.padded
    nh, nw = geo.grid
    # roll by -shift: the shifted map's row a holds the padded map's row (a + shift) mod Hp
    rows = ((torch.arange(hp, device=device) + geo.shift[1]) % hp).view(nh, 1, geo.window[1], 1)
    cols = ((torch.arange(wp, device=device) + geo.shift[2]) % wp).view(1, nw, 1, geo.window[2])
    cells = torch.where((rows < h) & (cols < w), rows * w + cols, -1).reshape(-1)  # nh,nw,wh,ww -> P
    valid = None if bool((cells >= 0).all()) else (cells >= 0).to(dtype).view(-1, 1, 1)
    return Layout(cells, valid, nh * nw)


def relayout_index(src: Layout, dst: Layout) -> torch.Tensor:
    """Tensor[P_dst]: the position in `src` of each position's cell in `dst` (0 for padding)."""
    real = src.cells >= 0
    position = torch.zeros(int(src.cells.max()) + 1, dtype=torch.long, device=src.cells.device)
    position[src.cells[real]] = torch.arange(src.cells.numel(), device=src.cells.device)[real]
    return position[dst.cells.clamp(min=0)]


def attention_bias(attn: nn.Module, geo: WindowGeometry, causal: bool, dtype: torch.dtype) -> torch.Tensor:
    """Relative position bias plus shift/causal mask in cell-major token order.

    Returns:
        Tensor[nW or 1, heads, N, N], N = n*T, token j = cell j // T of frame j % T. One window's
        bias stands for all where every window has the same (no shift in use).
    """
    t, n = geo.window[0], geo.cells
    bias = attn.get_relative_position_bias(list(geo.window)).to(dtype)  # 1,heads,N,N frame-major
    mask = window_mask(geo.padded, geo.window, geo.shift, causal, bias.device, dtype)
    if mask is not None:
        bias = bias + (mask[:1] if bool((mask == mask[:1]).all()) else mask)[:, None]
    order = (torch.arange(t, device=bias.device)[None, :] * n + torch.arange(n, device=bias.device)[:, None])
    order = order.reshape(-1)  # cell-major position -> frame-major token
    return bias[:, :, order][:, :, :, order]


def query_bias(bias: torch.Tensor, streams: int, query_frames: int, num_frames: int) -> torch.Tensor:
    """The rows of `bias` for the last `query_frames` frames' queries, ready for `attend`.

    Args:
        bias: Tensor[nW or 1, heads, N, N] from `attention_bias`.
        streams: S, the streams (or clips) attended at once.
        query_frames: Fq, the newest frames whose queries are computed; num_frames: T.

    Returns:
        Tensor[1 or S*nW, heads, n*Fq, N]. A 4-D mask must broadcast over the S*nW batch, which
        per-window masks do not, so those are repeated per stream.
    """
    n = bias.shape[-1] // num_frames
    frames = torch.arange(num_frames - query_frames, num_frames, device=bias.device)
    rows = (torch.arange(n, device=bias.device)[:, None] * num_frames + frames[None, :]).reshape(-1)
    rows = bias[:, :, rows]
    return rows if rows.shape[0] == 1 else rows.repeat(streams, 1, 1, 1)


def relayout(x: torch.Tensor, index: torch.Tensor | None) -> torch.Tensor:
    """Tokens Tensor[S, P_src, ...] -> Tensor[S, P_dst, ...] gathered by `relayout_index` (None: as is)."""
    return x if index is None else x.index_select(1, index)


def attend(attn: nn.Module, q: torch.Tensor, kv: torch.Tensor, bias: torch.Tensor, windows: int) -> torch.Tensor:
    """Window attention of the last Fq frames' queries over all T frames' keys/values, then `attn.proj`.

    Args:
        attn: The layer's attention (`num_heads`, `proj`).
        q: Tensor[S, P, Fq, C] in a window layout of `windows` windows.
        kv: Keys and values Tensor[S, P, T, 2C], same layout.
        bias: Tensor[1 or S*nW, heads, n*Fq, n*T] from `query_bias`.

    Returns:
        Tensor[S, P, Fq, C].
    """
    s, p, fq, c = q.shape
    heads = attn.num_heads
    # 4-D inputs: CPU and GPU SDPA take a fused kernel for them (5-D falls back to the slow path)
    q = q.reshape(s * windows, -1, heads, c // heads).transpose(1, 2)  # S*nW,heads,n*Fq,hd
    kv = kv.reshape(s * windows, -1, 2, heads, c // heads).permute(2, 0, 3, 1, 4)  # 2,S*nW,heads,n*T,hd
    y = F.scaled_dot_product_attention(q, kv[0], kv[1], attn_mask=bias)
    return attn.proj(y.transpose(1, 2).reshape(s, p, fq, c))


def normed(layer: nn.Module, x: torch.Tensor, layout: Layout) -> torch.Tensor:
    """`norm1` of tokens Tensor[S, P, F, C], zero at padding (the clip model pads after the norm)."""
    y = layer.norm1(x)
    return y if layout.valid is None else y * layout.valid


def finish_layer(layer: nn.Module, residual: torch.Tensor, attended: torch.Tensor) -> torch.Tensor:
    """Residual and MLP of a Swin layer on Tensor[S, P, F, C]."""
    y = residual + attended
    return y + layer.mlp(layer.norm2(y))


def layer_all_frames(layer: nn.Module, x: torch.Tensor, layout: Layout, bias: torch.Tensor,
                     qkv: torch.Tensor | None = None) -> torch.Tensor:
    """One Swin layer for every frame, Tensor[S, P, T, C] in the layer's layout -> same.

    Args:
        bias: `query_bias` rows of all T frames.
        qkv: Optional `attn.qkv(normed(x))`, Tensor[S, P, T, 3C] (frame-local, so a stream can
            cache it per frame).
    """
    if qkv is None:
        qkv = layer.attn.qkv(normed(layer, x, layout))
    c = x.shape[-1]
    return finish_layer(layer, x, attend(layer.attn, qkv[..., :c], qkv[..., c:], bias, layout.windows))


def layer_newest_frame(layer: nn.Module, x: torch.Tensor, layout: Layout, bias: torch.Tensor) -> torch.Tensor:
    """One Swin layer for the newest frame only: Tensor[S, P, T, C] -> Tensor[S, P, 1, C].

    Keys and values come from all T frames, the queries, projection and MLP from the newest;
    `bias` holds the `query_bias` rows of the newest frame.
    """
    c = x.shape[-1]
    a = normed(layer, x, layout)
    weight, bias_qkv = layer.attn.qkv.weight, layer.attn.qkv.bias
    q = F.linear(a[:, :, -1:], weight[:c], bias_qkv[:c])
    kv = F.linear(a, weight[c:], bias_qkv[c:])
    return finish_layer(layer, x[:, :, -1:], attend(layer.attn, q, kv, bias, layout.windows))


@dataclass
class BlockPlan:
    """Layouts, gathers and biases of a temporal block at one feature-map size and device.

    Attributes:
        layouts: Per layer, its window layout.
        enter: Per layer, the gather from the previous layer's layout (the frame layout for the
            first), None where the layouts agree.
        leave: The gather from the last layer's layout back to the frame layout.
        biases: Per layer, `attention_bias`.
    """

    layouts: list[Layout]
    enter: list[torch.Tensor | None]
    leave: torch.Tensor
    biases: list[torch.Tensor]


def plan_block(block: TemporalBlock, height: int, width: int, device: torch.device,
               dtype: torch.dtype) -> BlockPlan:
    """The `BlockPlan` of `block` for H x W feature maps."""
    frame = frame_layout(height, width, device)
    layouts, enter, biases = [], [], []
    previous = frame
    for layer in block.layers:
        geo = newest_frame_geometry(layer.attn, block.num_frames, height, width)
        layout = window_layout(geo, device, dtype)
        same = torch.equal(layout.cells, previous.cells)
        enter.append(None if same else relayout_index(previous, layout))
        biases.append(attention_bias(layer.attn, geo, layer.attn.causal, dtype))
        layouts.append(layout)
        previous = layout
    return BlockPlan(layouts, enter, relayout_index(previous, frame), biases)


def newest_frame_block(block: TemporalBlock, x: torch.Tensor, plan: BlockPlan | None = None) -> torch.Tensor:
    """A temporal block's output for the newest frame of each clip, without caches.

    Args:
        block: The level's temporal block (eval mode).
        x: Features Tensor[B, T, C, H, W], oldest frame first.
        plan: `plan_block` for this size, if already made (an exported graph then holds its
            gathers and biases as constants instead of computing them).

    Returns:
        Tensor[B, C, H, W], equal to the clip model's output for the last frame.
    """
    b, t, c, h, w = x.shape
    plan = plan or plan_block(block, h, w, x.device, x.dtype)
    tokens = x.permute(0, 3, 4, 1, 2).reshape(b, h * w, t, c)  # B,T,C,H,W -> B,HW,T,C
    y = tokens if block.proj_in is None else block.proj_in(tokens)
    last = len(block.layers) - 1
    for i, layer in enumerate(block.layers):
        y = relayout(y, plan.enter[i])
        frames = 1 if i == last else t
        bias = query_bias(plan.biases[i], b, frames, t)
        y = (layer_newest_frame if i == last else layer_all_frames)(layer, y, plan.layouts[i], bias)
    y = relayout(y, plan.leave)[:, :, 0]  # B,HW,C'
    out = y if block.proj_out is None else tokens[:, :, -1] + block.proj_out(y)
    return out.transpose(1, 2).reshape(b, c, h, w)


def all_frames_block(block: TemporalBlock, x: torch.Tensor) -> torch.Tensor:
    """A temporal block for every frame of each clip with these kernels (as `block(x)`, for comparisons).

    Args:
        x: Features Tensor[B*T, C, H, W], the frames of a clip adjacent.

    Returns:
        Tensor[B*T, C, H, W].
    """
    bt, c, h, w = x.shape
    b, t = bt // block.num_frames, block.num_frames
    plan = plan_block(block, h, w, x.device, x.dtype)
    tokens = x.view(b, t, c, h * w).permute(0, 3, 1, 2)  # B*T,C,H,W -> B,HW,T,C
    y = tokens if block.proj_in is None else block.proj_in(tokens)
    for i, layer in enumerate(block.layers):
        y = layer_all_frames(layer, relayout(y, plan.enter[i]), plan.layouts[i], query_bias(plan.biases[i], b, t, t))
    y = relayout(y, plan.leave)
    out = y if block.proj_out is None else tokens + block.proj_out(y)
    return out.permute(0, 2, 3, 1).reshape(bt, c, h, w)
