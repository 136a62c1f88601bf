"""Visual heads of SCAN (paper: "Visual Head" of the Methodology and "Details of Visual Head" of the
supplementary, Figure 3).

- :class:`ChannelSelfAttention2d`: the SAGAN self-attention of Zhang et al. (2019) with the paper's change:
  the 1x1 query and key convolutions keep the input channel count and are followed by a channel-wise softmax.
- :class:`SAResNet18`: ResNet18 (torchvision, random init, nothing downloaded) with one attention module at
  its head (after the stem) and one at its tail (after ``layer4``).
- :class:`SmallSATrunk`: a four-conv trunk with the same two attention modules, for the CPU preset.
- :class:`VisualHead`: an RGB trunk and an optional depth trunk, concatenated, then a dense layer, LeakyReLU
  and dropout (0.5 in the paper) to a 128-d frame embedding.

All modules are stateless beyond their parameters, so their parameter names are part of every checkpoint of
the policies built on them (SCAN and the baselines): rename nothing.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
import torchvision
from torch import Tensor, nn

TRUNKS = ("small", "sa_resnet18")
POOLINGS = ("mean", "keypoints", "multiscale")
N_FINE_KEYPOINTS = 32


class SpatialSoftmax(nn.Module):
    """Keypoint pooling (Levine et al. 2016; robomimic, Diffusion Policy): for each channel, the expected
    (x, y) image position under the softmax of its feature map, with a learnable temperature. It keeps where
    things are, which the global mean throws away. (B, C, H, W) -> (B, 2C), coordinates in [-1, 1]."""

    def __init__(self):
        super().__init__()
        self.log_temperature = nn.Parameter(torch.zeros(1))

    def forward(self, x: Tensor) -> Tensor:
        b, c, h, w = x.shape
        attn = F.softmax(x.flatten(2) / self.log_temperature.exp(), dim=-1).view(b, c, h, w)
        xs = torch.linspace(-1, 1, w, device=x.device, dtype=x.dtype)
        ys = torch.linspace(-1, 1, h, device=x.device, dtype=x.dtype)
        return torch.cat([(attn.sum(2) * xs).sum(-1), (attn.sum(3) * ys).sum(-1)], dim=-1)


def pool(x: Tensor, keypoints: SpatialSoftmax | None) -> Tensor:
    """The trunks' output: the global mean of the final map (the paper), or its keypoints."""
    return x.mean(dim=(2, 3)) if keypoints is None else keypoints(x)


class FineKeypoints(nn.Module):
    """Keypoints of an early, fine (H/4) feature map: a 1x1 convolution to ``N_FINE_KEYPOINTS`` maps, then
    :class:`SpatialSoftmax`. A 2-3 px object (the cube in a 64 px frame) is one cell of the trunk's H/8 or
    H/16 map but several of the H/4 one, so its expected position there is sub-pixel accurate. The
    "multiscale" pooling concatenates these with the global mean of the final map (the paper's output)."""

    def __init__(self, channels: int):
        super().__init__()
        self.conv = nn.Conv2d(channels, N_FINE_KEYPOINTS, kernel_size=1)
        self.softmax = SpatialSoftmax()

    def forward(self, x: Tensor) -> Tensor:
        return self.softmax(self.conv(x))


class ChannelSelfAttention2d(nn.Module):
    """Modified SAGAN self-attention (supplementary Figure 3, top).

    With x: (B, C, N) the flattened feature map, q = softmax_c(W_q x), k = softmax_c(W_k x), v = W_v x (all
    C channels), attention A = softmax_j(q_i^T k_j): (B, N, N), and the output is x + gamma * v A^T with a
    learnable scalar gamma initialised to 0 (as in SAGAN), so the module starts as the identity.
    """

    def __init__(self, channels: int):
        super().__init__()
        self.query = nn.Conv2d(channels, channels, kernel_size=1)
        self.key = nn.Conv2d(channels, channels, kernel_size=1)
        self.value = nn.Conv2d(channels, channels, kernel_size=1)
        self.gamma = nn.Parameter(torch.zeros(1))

    def forward(self, x: Tensor) -> Tensor:
        """x: (B, C, H, W) -> (B, C, H, W)."""
        b, c, h, w = x.shape
        q = F.softmax(self.query(x).flatten(2), dim=1)  # (B, C, N), channel-wise softmax
        k = F.softmax(self.key(x).flatten(2), dim=1)  # (B, C, N)
        v = self.value(x).flatten(2)  # (B, C, N)
        attn = F.softmax(torch.bmm(q.transpose(1, 2), k), dim=-1)  # (B, N, N)
        out = torch.bmm(v, attn.transpose(1, 2)).view(b, c, h, w)
        return x + self.gamma * out


def _attention(channels: int, enabled: bool) -> nn.Module:
    return ChannelSelfAttention2d(channels) if enabled else nn.Identity()


class SAResNet18(nn.Module):
    """SA-ResNet18 (supplementary Figure 3, middle): ResNet18 with self-attention at its head and tail.

    Args:
        in_channels: 3 for RGB, 1 for depth.
        pooling: "mean" (global average pooling, the paper), "keypoints" (:class:`SpatialSoftmax`) or
            "multiscale" (the mean plus :class:`FineKeypoints` of `layer1`'s H/4 map).
    Output: (B, 512) after global average pooling, (B, 1024) keypoints, (B, 576) multiscale.
    """

    def __init__(self, in_channels: int, pooling: str = "mean", self_attention: bool = True):
        super().__init__()
        self.keypoints = SpatialSoftmax() if pooling == "keypoints" else None
        self.fine = FineKeypoints(64) if pooling == "multiscale" else None
        self.out_dim = 512 * (2 if self.keypoints is not None else 1)
        self.out_dim += 2 * N_FINE_KEYPOINTS if self.fine is not None else 0
        resnet = torchvision.models.resnet18(weights=None)
        if in_channels != 3:
            resnet.conv1 = nn.Conv2d(in_channels, 64, kernel_size=7, stride=2, padding=3, bias=False)
        self.stem = nn.Sequential(resnet.conv1, resnet.bn1, resnet.relu, resnet.maxpool)
        self.head_attention = _attention(64, self_attention)
        self.layers = nn.Sequential(resnet.layer1, resnet.layer2, resnet.layer3, resnet.layer4)
        self.tail_attention = _attention(512, self_attention)

    def forward(self, x: Tensor) -> Tensor:
        """x: (B, in_channels, H, W) -> (B, out_dim)."""
        x = self.layers[0](self.head_attention(self.stem(x)))  # H/4
        out = pool(self.tail_attention(self.layers[1:](x)), self.keypoints)
        return out if self.fine is None else torch.cat([out, self.fine(x)], dim=-1)


class SmallSATrunk(nn.Module):
    """CPU-preset trunk: four strided convolutions with the same head and tail attention as SA-ResNet18.

    The head attention sits after the third convolution (H/8 x W/8 positions: 64 for 64 px frames): at H/4 its
    (N, N) attention map cost ~60% of the trunk's training time on a CPU.

    Args:
        in_channels: 3 for RGB, 1 for depth.
        width: channels of the first convolution; later ones are 2x, 4x, 4x.
        pooling: "mean" (the paper's global average), "keypoints" (:class:`SpatialSoftmax`; the last
            convolution then keeps the H/8 map instead of halving it, so keypoints have 4x the positions) or
            "multiscale" (the mean plus :class:`FineKeypoints` of the second convolution's H/4 map).
    Output: (B, 4 * width) mean-pooled, (B, 8 * width) keypoints, (B, 4 * width + 64) multiscale.
    """

    def __init__(self, in_channels: int, width: int = 16, pooling: str = "mean", self_attention: bool = True):
        super().__init__()
        act = nn.LeakyReLU(0.2)
        self.keypoints = SpatialSoftmax() if pooling == "keypoints" else None
        last_stride = 1 if self.keypoints is not None else 2
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, width, 5, stride=2, padding=2), act,
            nn.Conv2d(width, 2 * width, 3, stride=2, padding=1), act,
            nn.Conv2d(2 * width, 4 * width, 3, stride=2, padding=1), act,
        )  # fmt: skip
        self.head_attention = _attention(4 * width, self_attention)
        self.layers = nn.Sequential(nn.Conv2d(4 * width, 4 * width, 3, stride=last_stride, padding=1), act)
        self.tail_attention = _attention(4 * width, self_attention)
        self.fine = FineKeypoints(2 * width) if pooling == "multiscale" else None
        self.out_dim = 4 * width * (2 if self.keypoints is not None else 1)
        self.out_dim += 2 * N_FINE_KEYPOINTS if self.fine is not None else 0

    def forward(self, x: Tensor) -> Tensor:
        """x: (B, in_channels, H, W) -> (B, out_dim)."""
        fine = self.stem[:4](x)  # H/4, after the second convolution and its activation
        out = pool(self.tail_attention(self.layers(self.head_attention(self.stem[4:](fine)))), self.keypoints)
        return out if self.fine is None else torch.cat([out, self.fine(fine)], dim=-1)


def make_trunk(
    name: str, in_channels: int, pooling: str = "mean", self_attention: bool = True
) -> SAResNet18 | SmallSATrunk:
    """Build the trunk named by the preset ("small" or "sa_resnet18") with its pooling; without its two
    self-attention modules when ``self_attention`` is False (supplementary Table 5's ablation)."""
    if pooling not in POOLINGS:
        raise ValueError(f"Unknown pooling {pooling!r}; available: {', '.join(POOLINGS)}.")
    if name == "sa_resnet18":
        return SAResNet18(in_channels, pooling=pooling, self_attention=self_attention)
    if name == "small":
        return SmallSATrunk(in_channels, pooling=pooling, self_attention=self_attention)
    raise ValueError(f"Unknown trunk {name!r}; available: {', '.join(TRUNKS)}.")


class VisualHead(nn.Module):
    """Visual head (supplementary Figure 3, bottom): RGB and depth trunks -> concat -> dense -> dropout.

    Args:
        trunk: "small" or "sa_resnet18".
        use_depth: whether a depth trunk is built (``Visual_rgbd``); ``Visual_crop`` and RGB-only datasets
            use the RGB trunk alone.
        embed_dim: output size (128 in the paper, Table 2).
        dropout: dropout rate (0.5 in the paper).
        image_size: frames are resized to (image_size, image_size) if they differ.
        pooling: the trunks' pooling, "mean" (the paper) or "keypoints".
        self_attention: the trunks' self-attention modules (False: the ablation of supp. Table 5).
    """

    def __init__(
        self,
        trunk: str,
        use_depth: bool,
        embed_dim: int,
        dropout: float,
        image_size: int,
        pooling: str = "mean",
        self_attention: bool = True,
    ):
        super().__init__()
        self.image_size = image_size
        self.rgb_trunk = make_trunk(trunk, 3, pooling, self_attention)
        self.depth_trunk = make_trunk(trunk, 1, pooling, self_attention) if use_depth else None
        feat_dim = self.rgb_trunk.out_dim + (self.depth_trunk.out_dim if use_depth else 0)
        self.proj = nn.Sequential(nn.Linear(feat_dim, embed_dim), nn.LeakyReLU(0.2), nn.Dropout(dropout))

    def forward(self, rgb: Tensor, depth: Tensor | None = None) -> Tensor:
        """rgb: (N, 3, H, W), depth: (N, 1, H, W) or None, both float in [0, 1] -> (N, embed_dim)."""
        feats = [self.rgb_trunk(self._resize(rgb))]
        if self.depth_trunk is not None:
            if depth is None:
                raise ValueError("This visual head was built with a depth trunk but got no depth frames.")
            feats.append(self.depth_trunk(self._resize(depth)))
        return self.proj(torch.cat(feats, dim=-1))

    def _resize(self, x: Tensor) -> Tensor:
        if x.shape[-2:] == (self.image_size, self.image_size):
            return x
        return F.interpolate(x, size=(self.image_size, self.image_size), mode="bilinear", antialias=True)


def random_shift(x: Tensor, pad: int, generator: torch.Generator | None = None) -> Tensor:
    """DrQ's random shift (Kostrikov et al. 2020, arxiv.org/abs/2004.13649): replicate-pad each image by
    ``pad`` pixels and crop it back at a random integer offset, independently per image.

    Args:
        x: (N, C, H, W) float images; channels stacked together (e.g. RGB + depth) move together.
    """
    if pad == 0:
        return x
    n, _, h, w = x.shape
    padded = F.pad(x, (pad, pad, pad, pad), mode="replicate")
    shift = torch.randint(0, 2 * pad + 1, (n, 2), generator=generator).to(x.device)
    rows = (torch.arange(h, device=x.device)[None] + shift[:, :1])[:, :, None].expand(n, h, w)
    cols = (torch.arange(w, device=x.device)[None] + shift[:, 1:])[:, None, :].expand(n, h, w)
    index = (rows * (w + 2 * pad) + cols).flatten(1)[:, None].expand(-1, x.shape[1], -1)
    return padded.flatten(2).gather(2, index).view_as(x)


def random_channel_gain(x: Tensor, spread: float, generator: torch.Generator | None = None) -> Tensor:
    """Each image's colour channels scaled by gains drawn uniformly in [1 - spread, 1 + spread], one per
    image and channel, clamped to [0, 1].

    Args:
        x: (N, C, H, W) float images in [0, 1].
    """
    if spread == 0:
        return x
    gain = 1 + spread * (2 * torch.rand(x.shape[:2], generator=generator) - 1)
    return (x * gain.to(x.device, x.dtype)[:, :, None, None]).clamp(0, 1)
