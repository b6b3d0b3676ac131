"""Per-level caches of the streaming engine: ring buffers of what each frame contributes to a clip.

`ExactLevelCache` keeps, for the last T frames, the temporal block's input tokens and its first
layer's q/k/v (both depend on one frame only) and recomputes the rest for the current clip: its
output equals the clip model's. `LayerLevelCache` (causal models) keeps every layer's keys and
values: each frame's layers run once, when it is the newest. That is cheaper, but it is a sliding
window over the stream rather than the clip model: an old frame's layer-1+ inputs were computed
over its own last T frames, where the clip model recomputes them over a context cut at the clip's
start. Both fill their rings with the first frame of a stream, as `causal_clip` does.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch

from ..errors import ConfigError
from ..models.newest_frame import (
    attend,
    finish_layer,
    layer_all_frames,
    layer_newest_frame,
    normed,
    plan_block,
    query_bias,
    relayout,
)
from ..models.temporal import TemporalBlock


class Ring:
    """The last `length` values of a per-frame tensor for S streams, read oldest first without copying.

    Each value is written twice, at slots i and i + length of a 2*length buffer, so the last
    `length` values are always one contiguous slice along the frame dimension.

    Args:
        length: Frames kept.
        dim: The frame dimension of the buffer (>= 1; dimension 0 is the stream).
    """

    def __init__(self, length: int, dim: int = 1) -> None:
        self.length, self.dim = length, dim
        self.buffer: torch.Tensor | None = None
        self.newest = length - 1

    def push(self, value: torch.Tensor, fresh: torch.Tensor | None = None) -> None:
        """Append one frame per stream; `value` is the buffer's shape without the frame dimension.

        Args:
            value: Tensor[S, ...].
            fresh: Bool Tensor[S]: streams whose first frame this is, whose every slot is filled
                with `value` (the start-of-stream rule: earlier frames are the first frame).
        """
        value = value.unsqueeze(self.dim)
        if self.buffer is None or self.buffer.shape[0] != value.shape[0]:
            shape = list(value.shape)
            shape[self.dim] = 2 * self.length
            self.buffer = value.expand(shape).clone()
            self.newest = self.length - 1
            return
        self.newest = (self.newest + 1) % self.length
        self.buffer.narrow(self.dim, self.newest, 1).copy_(value)
        self.buffer.narrow(self.dim, self.newest + self.length, 1).copy_(value)
        if fresh is not None and bool(fresh.any()):
            self.buffer[fresh] = value[fresh]  # broadcast along the frame dimension

    def window(self, stride: int = 1) -> torch.Tensor:
        """The kept frames, oldest first, every `stride`-th ending at the newest: a view."""
        last = self.buffer.narrow(self.dim, self.newest + 1, self.length)
        if stride == 1:
            return last
        index = [slice(None)] * last.dim()
        index[self.dim] = slice(None, None, stride)
        return last[tuple(index)]

    def clear(self) -> None:
        self.buffer = None


class _LevelCache(ABC):
    """The `BlockPlan` of one level's block, fixed once the feature-map size is known."""

    def __init__(self, block: TemporalBlock, stride: int) -> None:
        self.block = block
        self.stride = stride
        self.length = (block.num_frames - 1) * stride + 1
        self.key: tuple | None = None

    def _prepare(self, x: torch.Tensor) -> None:
        key = (x.shape[-2], x.shape[-1], x.device, x.dtype)
        if self.key != key:
            self.plan = plan_block(self.block, x.shape[-2], x.shape[-1], x.device, x.dtype)
            self._query_biases: dict[tuple[int, int, int], torch.Tensor] = {}
            self.key = key
            self.clear()

    def _bias(self, layer: int, query_frames: int, streams: int) -> torch.Tensor:
        """`query_bias` of layer `layer`, built once per number of streams."""
        key = (layer, query_frames, streams)
        if key not in self._query_biases:
            self._query_biases[key] = query_bias(self.plan.biases[layer], streams, query_frames,
                                                 self.block.num_frames)
        return self._query_biases[key]

    def _tokens(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Tensor[S, C, H, W] -> (tokens [S, HW, C], block input [S, P0, C'] in the first layer's layout)."""
        self._prepare(x)
        tokens = x.flatten(2).transpose(1, 2)  # S,C,H,W -> S,HW,C
        u = tokens if self.block.proj_in is None else self.block.proj_in(tokens)
        return tokens, relayout(u, self.plan.enter[0])

    def _output(self, tokens: torch.Tensor, y: torch.Tensor, shape: torch.Size) -> torch.Tensor:
        """Newest-frame output [S, P, C'] in the last layer's layout -> Tensor[S, C, H, W]."""
        y = relayout(y, self.plan.leave)
        out = y if self.block.proj_out is None else tokens + self.block.proj_out(y)
        return out.transpose(1, 2).reshape(shape)

    @abstractmethod
    def clear(self) -> None:
        """Forget every stream (the next frame starts them all)."""

    @abstractmethod
    def step(self, x: torch.Tensor, fresh: torch.Tensor | None = None) -> torch.Tensor:
        """Newest frame's features Tensor[S, C, H, W] -> its temporal block output, same shape."""


class ExactLevelCache(_LevelCache):
    """Clip-exact streaming of one level: caches the block input and first-layer q/k/v per frame.

    Per new frame it runs `proj_in`, the first layer's norm and q/k/v for that frame only, the
    first layer's attention and MLP (and any middle layers) for all T frames, and the last layer
    for the newest frame's queries only.
    """

    def __init__(self, block: TemporalBlock, stride: int = 1) -> None:
        super().__init__(block, stride)
        self.inputs = Ring(self.length, dim=2)  # S,P0,2L,C
        self.qkv = Ring(self.length, dim=2)  # S,P0,2L,3C

    def clear(self) -> None:
        self.inputs.clear()
        self.qkv.clear()

    def step(self, x: torch.Tensor, fresh: torch.Tensor | None = None) -> torch.Tensor:
        """Newest frame's features Tensor[S, C, H, W] -> its temporal block output, same shape."""
        tokens, u = self._tokens(x)
        layers, plan, s, t = self.block.layers, self.plan, x.shape[0], self.block.num_frames
        first = layers[0]
        self.inputs.push(u, fresh)
        self.qkv.push(first.attn.qkv(normed(first, u[:, :, None], plan.layouts[0]))[:, :, 0], fresh)
        inputs, qkv = self.inputs.window(self.stride), self.qkv.window(self.stride)  # S,P0,T,C; S,P0,T,3C
        c = u.shape[-1]
        if len(layers) == 1:
            attended = attend(first.attn, qkv[:, :, -1:, :c], qkv[..., c:], self._bias(0, 1, s),
                              plan.layouts[0].windows)
            return self._output(tokens, finish_layer(first, inputs[:, :, -1:], attended)[:, :, 0], x.shape)
        y = layer_all_frames(first, inputs, plan.layouts[0], self._bias(0, t, s), qkv=qkv)
        for i in range(1, len(layers) - 1):
            y = layer_all_frames(layers[i], relayout(y, plan.enter[i]), plan.layouts[i], self._bias(i, t, s))
        last = len(layers) - 1
        y = layer_newest_frame(layers[last], relayout(y, plan.enter[last]), plan.layouts[last],
                               self._bias(last, 1, s))
        return self._output(tokens, y[:, :, 0], x.shape)


class LayerLevelCache(_LevelCache):
    """Causal streaming of one level with every layer cached: each frame's layers run once.

    Per new frame, each layer computes q/k/v, attention, projection and MLP for that frame only,
    attending to the cached keys/values of the last T frames at that layer. Equal to the clip
    model for a one-layer block; for deeper blocks see the module docstring.

    Raises:
        ConfigError: The block is not causal (an old frame's outputs would then depend on newer
            frames, so caching them would ignore what the model computes).
    """

    def __init__(self, block: TemporalBlock, stride: int = 1) -> None:
        if not all(layer.attn.causal for layer in block.layers):
            raise ConfigError("caching every temporal layer needs a causal model (temporal.causal = true)")
        super().__init__(block, stride)
        self.kv = [Ring(self.length, dim=2) for _ in block.layers]  # per layer S,P,2L,2C

    def clear(self) -> None:
        for ring in self.kv:
            ring.clear()

    def step(self, x: torch.Tensor, fresh: torch.Tensor | None = None) -> torch.Tensor:
        """Newest frame's features Tensor[S, C, H, W] -> its temporal block output, same shape."""
        tokens, y = self._tokens(x)
        y = y[:, :, None]  # S,P0,1,C
        c = y.shape[-1]
        for i, (layer, ring) in enumerate(zip(self.block.layers, self.kv, strict=True)):
            layout = self.plan.layouts[i]
            y = relayout(y, self.plan.enter[i]) if i else y
            qkv = layer.attn.qkv(normed(layer, y, layout))  # S,P,1,3C
            ring.push(qkv[:, :, 0, c:], fresh)
            attended = attend(layer.attn, qkv[..., :c], ring.window(self.stride), self._bias(i, 1, x.shape[0]),
                              layout.windows)
            y = finish_layer(layer, y, attended)
        return self._output(tokens, y[:, :, 0], x.shape)
