//! The NavOne network (paper §4.1–4.3): the Top-Down Map Fuser (`Concat(RGB, occupancy,
//! Embed(semantic))`, patch embedding with learned positional embeddings), the pose added to
//! every visual token, `L_cross` cross-attention layers in which visual tokens query the
//! projected text tokens, the ViT encoder with (optionally) Attention Residuals, and the
//! upsampling decoder to path and goal logits.

use super::config::{Modalities, ModelConfig};
use super::decoder::Decoder;
use super::encoder::Encoder;
use super::kernels;
use super::layers::{key_mask, linear, CrossLayer, Linear};
use candle_core::{Module, Result, Tensor};
use candle_nn::{embedding, Embedding, VarBuilder};
use navone_runtime::NUM_CATEGORIES;

/// One batch of network inputs, all on the model grid.
pub struct ModelInput {
    /// `[B, 3, H, W]`, RGB in [0, 1].
    pub rgb: Tensor,
    /// `[B, 1, H, W]`, 1 free / 0 obstacle.
    pub occ: Tensor,
    /// `[B, H, W]` u32 MP3D-41 ids.
    pub sem: Tensor,
    /// `[B, 2]`: start (column, row) on the grid divided by the grid size.
    pub position: Tensor,
    /// `[B, 4]`: start quaternion `[x, y, z, w]`.
    pub rotation: Tensor,
    /// `[B, T, text_dim]` per-token features of the frozen text encoder.
    pub text: Tensor,
    /// `[B, T]` 1 for tokens, 0 for padding.
    pub text_mask: Tensor,
}

pub struct NavOne {
    pub config: ModelConfig,
    /// The 41×D_sem semantic embedding (absent when the semantic layer is not read).
    sem_embed: Option<Embedding>,
    patch_embed: Linear,
    pos_embed: Tensor,
    pose_position: Linear,
    pose_rotation: Linear,
    text_proj: Linear,
    cross: Vec<CrossLayer>,
    encoder: Encoder,
    decoder: Decoder,
}

impl NavOne {
    pub fn new(config: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        let c = config;
        let patch_in = c.in_channels() * c.patch * c.patch;
        let cross = (0..c.cross_layers)
            .map(|i| {
                CrossLayer::new(
                    c.dim,
                    c.heads,
                    c.mlp_ratio,
                    c.attn_dropout,
                    vb.pp(format!("cross.{i}")),
                )
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            config: c.clone(),
            sem_embed: match c.modalities {
                Modalities::Rgb => None,
                _ => Some(embedding(NUM_CATEGORIES, c.sem_dim, vb.pp("sem_embed"))?),
            },
            patch_embed: linear(patch_in, c.dim, vb.pp("patch_embed"))?,
            pos_embed: vb.get_with_hints(
                (c.tokens(), c.dim),
                "pos_embed",
                candle_nn::Init::Randn {
                    mean: 0.0,
                    stdev: 0.02,
                },
            )?,
            pose_position: linear(2, c.dim, vb.pp("pose_position"))?,
            pose_rotation: linear(4, c.dim, vb.pp("pose_rotation"))?,
            text_proj: linear(c.text_dim, c.dim, vb.pp("text_proj"))?,
            cross,
            encoder: Encoder::new(c, vb.pp("encoder"))?,
            decoder: Decoder::new(c, vb.pp("decoder"))?,
        })
    }

    /// The fused map `[B, C_in, H, W]` cut into patches and embedded: `[B, N, D]`. It reads
    /// the map layers alone (`rgb`, `occ`, `sem` as in [`ModelInput`]), so a planner can
    /// compute it once per map.
    pub fn visual_tokens(&self, rgb: &Tensor, occ: &Tensor, sem: &Tensor) -> Result<Tensor> {
        let c = &self.config;
        let (b, _, h, w) = rgb.dims4()?;
        let sem = match &self.sem_embed {
            Some(e) => Some(e.forward(sem)?.permute((0, 3, 1, 2))?),
            None => None,
        };
        let fused = match (c.modalities, sem) {
            (Modalities::All, Some(sem)) => Tensor::cat(&[rgb, occ, &sem], 1)?,
            (Modalities::Sem, Some(sem)) => sem,
            _ => rgb.clone(),
        };
        let (p, s) = (c.patch, c.side());
        let patches = fused
            .reshape((b, c.in_channels(), s, p, s, p))?
            .permute((0, 2, 4, 1, 3, 5))?
            .reshape((b, s * s, c.in_channels() * p * p))?;
        debug_assert_eq!((h, w), (c.grid, c.grid));
        kernels::add_rows(&self.patch_embed.forward(&patches)?, &self.pos_embed)
    }

    /// The four features the paper's Appendix E compares, each `[B, D]`: the visual tokens
    /// (mean over patches, positional embedding included), the projected instruction (mean
    /// over its tokens), `h_rot` and `h_pos`.
    pub fn features(&self, x: &ModelInput) -> Result<[Tensor; 4]> {
        let visual = self.visual_tokens(&x.rgb, &x.occ, &x.sem)?.mean(1)?;
        let m = x.text_mask.unsqueeze(2)?;
        let text = self
            .text_proj
            .forward(&x.text)?
            .broadcast_mul(&m)?
            .sum(1)?
            .broadcast_div(&m.sum(1)?)?;
        Ok([
            visual,
            text,
            self.pose_rotation.forward(&x.rotation)?,
            self.pose_position.forward(&x.position)?,
        ])
    }

    /// Logits `[B, 2, H, W]` (channel 0 path, 1 goal).
    pub fn forward(&self, x: &ModelInput, train: bool) -> Result<Tensor> {
        let visual = self.visual_tokens(&x.rgb, &x.occ, &x.sem)?;
        self.forward_from_visual(&visual, x, train)
    }

    /// [`forward`](Self::forward) on visual tokens computed before (`visual_tokens` of the
    /// same map layers); `x`'s map layers are not read.
    pub fn forward_from_visual(
        &self,
        visual: &Tensor,
        x: &ModelInput,
        train: bool,
    ) -> Result<Tensor> {
        let pose = (self.pose_position.forward(&x.position)?
            + self.pose_rotation.forward(&x.rotation)?)?
        .unsqueeze(1)?;
        let mut h = visual.broadcast_add(&pose)?;
        let text = self.text_proj.forward(&x.text)?;
        let mask = key_mask(&x.text_mask)?;
        for layer in &self.cross {
            h = layer.forward(&h, &text, &mask, train)?;
        }
        let h = self.encoder.forward(&h, &self.pos_embed, train)?;
        self.decoder.forward(&h, train)
    }
}
