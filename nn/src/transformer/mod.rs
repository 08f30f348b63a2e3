//! What a small decision transformer needs: [`Embedding`] tables, [`Dropout`] with its own
//! seeded stream, [`CausalSelfAttention`] (fused QKV, scaled dot product, causal mask,
//! softmax, output projection) and the pre-LayerNorm [`TransformerBlock`] with its GELU MLP,
//! each with an explicit backward pass into buffers reused across steps.

mod attention;
mod block;
mod dropout;
mod embedding;

pub use attention::CausalSelfAttention;
pub use block::{BlockConfig, TransformerBlock};
pub use dropout::Dropout;
pub use embedding::Embedding;
