// The sizes and switches of the GCRayDiffusion network (docs/model.md) and of its losses, read
// from a TOML file (configs/*.toml) and written into checkpoints as JSON.
#pragma once

#include <string>
#include <vector>

namespace gcray::net {

// The defaults are configs/default.toml: sized so that a batch-8 training step fits a 2-core CPU
// (DESIGN.md §5's widths 128-256 are its starting point; see that file's header).
struct EncoderConfig {
    int width = 64;    // We, a multiple of 32 (head dim 32) and of 4 (2-D sin-cos positions)
    int depth = 3;     // transformer blocks
    int mlp_ratio = 4; // MLP hidden width = mlp_ratio * width
    int conv_stem = 0; // channels of a 3x3 convolution + GELU before the patch embedding; 0 = none
};

struct TriplaneConfig {
    int width = 64;       // Wh, a multiple of 32
    int query_res = 12;   // Rq: 3 Rq^2 learned query tokens (the planes' detail)
    int cross_blocks = 1; // cross-attention blocks (queries attend to all image tokens)
    int self_blocks = 1;  // self-attention blocks over the query tokens
    int mlp_ratio = 4;
    int channels = 16;   // C of each plane
    int resolution = 36; // R of the planes the SDF reads (>= query_res)
    float bound = 0.5f;  // the planes cover [-bound, bound]^3 of the normalised frame, where
                         // the object (unit sphere, camera 0 at distance >= 2.47) is <= 0.41
};

struct SdfConfig {
    int hidden = 64;            // width of the decoder's hidden layers
    int layers = 2;             // hidden layers
    float beta = 100.f;         // softplus sharpness
    std::string reduce = "sum"; // "sum" (Cf = C) or "concat" (Cf = 3C) of the three lookups
};

struct DenoiserConfig {
    int width = 64; // Wd, a multiple of 32
    int depth = 4;  // DiT blocks
    int mlp_ratio = 4;
    std::string prediction = "x0"; // "x0" (R_0) or "eps"
    bool sdf_condition = true;     // false: zeros instead of F_theta(e(R_t)) (RayDiffusion-like)
    bool detach_condition = false; // true: no gradient from the denoiser into F_theta
};

struct DiffusionConfig {
    int steps = 100;          // T
    float beta_start = 1e-4f; // linear betas beta_start .. beta_end
    float beta_end = 0.2f;
};

struct LossConfig {
    float lambda_sdf = 1.f;
    float lambda_eik = 0.1f;
    float lambda_surf = 0.1f;
    float eik_step = 0.01f; // h of the central differences of L_eik
};

struct ModelConfig {
    std::string name = "default";
    int image_size = 64; // I, a multiple of patch
    int patch = 8;       // P
    int max_views = 8;   // the largest N the model is planned for
    EncoderConfig encoder;
    TriplaneConfig triplane;
    SdfConfig sdf;
    DenoiserConfig denoiser;
    DiffusionConfig diffusion;
    LossConfig loss;
};

// Throws InvalidArgument naming the field and the problem unless every size is supported.
void validate(const ModelConfig& c);

// Reads a TOML file (tables [model], [encoder], [triplane], [sdf], [denoiser], [diffusion],
// [loss]; every key optional, defaults as above). Unknown tables or keys, wrong types and
// unsupported values are errors naming the file, the key and the problem.
ModelConfig load_config_toml(const std::string& path);
ModelConfig parse_config_toml(const std::string& text, const std::string& source_name);

// The config as one JSON object (the same tables and keys), and back (checkpoint metadata).
std::string config_to_json(const ModelConfig& c);
ModelConfig config_from_json(const std::string& json, const std::string& source_name);

// The keys whose values differ between the JSON forms of two configs, dotted ("denoiser.width"),
// in the order the JSON lists them: empty when a run may continue from a checkpoint of `a` in `b`.
std::vector<std::string> config_differences(const ModelConfig& a, const ModelConfig& b);
// The JSON text of one dotted key's value ("64", "\"x0\"", "true"), for messages about a
// difference. Throws InvalidArgument for a key the config does not have.
std::string config_value(const ModelConfig& c, const std::string& key);

} // namespace gcray::net
