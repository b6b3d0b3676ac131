"""The window attention equals torchvision's Video-Swin attention; masks behave."""

import pytest
import torch
from torchvision.models.video.swin_transformer import ShiftedWindowAttention3d

from transvisdrone.models.temporal import ClipWindowAttention


@pytest.mark.parametrize("size,shift", [((5, 16, 16), [0, 4, 4]), ((5, 12, 20), [0, 4, 4]),
                                        ((3, 5, 6), [0, 4, 4]), ((5, 16, 16), [0, 0, 0]),
                                        ((5, 16, 16), [2, 4, 4])])
def test_matches_torchvision_shifted_window_attention(size, shift):
    torch.manual_seed(0)
    window = [3, 8, 8] if shift[0] else [5, 8, 8]
    ours = ClipWindowAttention(32, window, shift, num_heads=2).eval()
    ref = ShiftedWindowAttention3d(32, window, shift, num_heads=2).eval()
    ref.load_state_dict(ours.state_dict())
    x = torch.randn(2, *size, 32)
    with torch.no_grad():
        torch.testing.assert_close(ours(x), ref(x), atol=1e-5, rtol=1e-5)


def test_causal_attention_ignores_future_frames():
    torch.manual_seed(0)
    attn = ClipWindowAttention(16, [4, 8, 8], [0, 4, 4], num_heads=1, causal=True).eval()
    x = torch.randn(1, 4, 8, 8, 16)
    y = x.clone()
    y[:, 3] += 1.0
    with torch.no_grad():
        a, b = attn(x), attn(y)
    torch.testing.assert_close(a[:, :3], b[:, :3], atol=0, rtol=0)
    assert not torch.allclose(a[:, 3], b[:, 3])
