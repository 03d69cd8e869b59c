// `gcray train`: joint training of the ray diffusion model and its SDF on procedural scenes
// (issue 9, DESIGN.md section 6) through train/trainer.hpp; progress on stderr (a rewritten line
// on a terminal), JSON-lines log, curves and checkpoints in the run folder.
#include "examples/gcray/commands.hpp"

#include "io/atomic_file.hpp"
#include "io/checkpoint.hpp"
#include "io/train_checkpoint.hpp"
#include "model/net/config.hpp"
#include "runtime/context.hpp"
#include "runtime/error.hpp"
#include "train/data_splits.hpp"
#include "train/diagnosis.hpp"
#include "train/trainer.hpp"
#include "train/validation.hpp"

#include <nlohmann/json.hpp>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>
#include <unistd.h>

namespace gcray::cli {

namespace {

const char* kHelp =
    "usage: gcray train --config FILE.toml --run DIR [options]\n"
    "       gcray train --resume DIR [--hours H] [--stop-at-step K]\n"
    "       gcray train --validate DIR [--checkpoint FILE]\n"
    "                                    (validate a run's last checkpoint; JSON on stdout)\n"
    "       gcray train --diagnose DIR [--checkpoint FILE] [--out FILE.json]\n"
    "                                    (where its poses fail, on the validation split:\n"
    "                                    one-step R^_0 from GT noised to t = 10..99, DDIM\n"
    "                                    from GT at t, DDIM and DDPM from noise, the floor;\n"
    "                                    by pair angle and object kind; Markdown on stdout)\n"
    "       gcray train --export DIR --out WEIGHTS_DIR [--f16] [--overwrite]\n"
    "                                    (a run's EMA weights for shipping, e.g. as weights/)\n\n"
    "Trains the network of FILE.toml (configs/default.toml is the shipped one) on procedural\n"
    "scenes pre-rendered once into --data (rendered on the first run, then reused), and writes\n"
    "into DIR: options.json, config.json, log.jsonl (one JSON object per line: \"train\" every\n"
    "--log-every steps, \"val\" per validation), curves.png, weights.safetensors (the EMA\n"
    "weights) and checkpoints/step_*.safetensors (weights, EMA, AdamW moments, step; the last\n"
    "--keep-last). SIGINT/SIGTERM write a checkpoint and exit; --resume DIR continues the run\n"
    "exactly (batch k depends only on the seed and k).\n\n"
    "  --config FILE        network config (TOML)\n"
    "  --run DIR            run folder (must not hold a run yet)\n"
    "  --resume DIR         continue the run in DIR from its last checkpoint\n"
    "  --data DIR           pre-rendered scenes (default /var/tmp/gcray-data)\n"
    "  --train-scenes K     training scenes, seeds 0..K-1 (default 20000)\n"
    "  --val-scenes K       held-out scenes from seed 1e9 (default 64)\n"
    "  --steps K            total steps; the cosine schedule ends there (default 60000)\n"
    "  --hours H            stop cleanly after H hours of training in all (default: no limit)\n"
    "  --stop-at-step K     stop cleanly at step K; the schedule still ends at --steps (an\n"
    "                       ablation trained exactly as far as the run it is compared with)\n"
    "  --batch B            scenes per step (default 8)\n"
    "  --views A:B          N uniform in A..B per batch (default 2:8)\n"
    "  --lr LR              peak learning rate (default 3e-4); --warmup K steps (default 1000)\n"
    "  --seed S             initialisation and data order (default 0)\n"
    "  --ema-decay D        EMA of the weights (default 0.999)\n"
    "  --validate-every K   steps between validations (default 2000; 0 = never)\n"
    "  --val-steps K        DDIM steps of the validation sampler (default 20)\n"
    "  --checkpoint-minutes M  (default 10)   --keep-last K (default 3)   --log-every K (25)\n"
    "  --render-size PX     renders are PX^2 before the crop to the model's size (default 96)\n"
    "  --curriculum K[:DEG] for the first K steps the views of an example lie within a limit\n"
    "                       of its first view that grows from DEG (default 45) to 180 degrees\n"
    "  --no-textures        every object one uniform albedo (a study arm; use its own --data)\n"
    "  --prepare-only       render the data splits (resumable) and exit; needs no --run\n"
    "  --prepare-worker I/W with --prepare-only: render only shards k = I mod W (run W of\n"
    "                       these side by side to use W cores)\n"
    "  --init-from WEIGHTS  start from trained weights (a weights file or folder, e.g. the\n"
    "                       committed weights/, when a run's folder was lost): parameters and\n"
    "                       EMA from it, the step and training time from its metadata (so the\n"
    "                       schedule, the data order and --hours go on); AdamW starts afresh\n"
    "  --no-sdf-condition   ablation: the denoiser sees zeros instead of F(e(R_t))\n"
    "  --no-surface-loss    ablation: lambda_surf = 0\n"
    "  --device SEL         OpenCL device (index or name substring)\n"
    "  --export DIR         write the EMA weights of DIR's last checkpoint to --out as\n"
    "                       weights.safetensors (--f16: half precision, half the size) with\n"
    "                       config.json, options.json, log.jsonl and curves.png beside them,\n"
    "                       all or nothing (an existing --out only with --overwrite)\n\n"
    "Exit codes: 0 finished, budget reached or stopped by a signal (checkpoint written),\n"
    "1 usage, 2 bad input (config, data, checkpoint: the message names the file), 3 device.\n";

void parse_views(const std::string& spec, train::TrainOptions& o) {
    const std::size_t colon = spec.find(':');
    try {
        if (colon == std::string::npos) {
            o.n_min = o.n_max = std::stoi(spec);
        } else {
            o.n_min = std::stoi(spec.substr(0, colon));
            o.n_max = std::stoi(spec.substr(colon + 1));
        }
    } catch (const std::exception&) {
        throw UsageError("--views must be N or A:B, got '" + spec + "'");
    }
}

// A run's options, and the checkpoint that --validate and --diagnose read: `checkpoint` when
// given (e.g. RUN/at-2h.safetensors), else the run's last intact one.
struct RunCheckpoint {
    train::TrainOptions options;
    std::string checkpoint;
    std::int64_t step = 0;
};
RunCheckpoint run_checkpoint(const std::string& run_dir, const std::string& checkpoint,
                             const char* what) {
    const std::string options_path = (std::filesystem::path(run_dir) / "options.json").string();
    RunCheckpoint r;
    r.options = train::options_from_json(io::read_file_bytes(options_path), options_path);
    if (!checkpoint.empty()) {
        r.checkpoint = checkpoint;
    } else {
        const auto last = io::latest_train_checkpoint(run_dir);
        if (!last)
            throw InvalidArgument(run_dir + ": no checkpoint to " + what);
        r.checkpoint = last->string();
    }
    r.step = io::check_train_checkpoint(io::read_safetensors(r.checkpoint)).step;
    return r;
}

// That checkpoint's EMA weights in a network with the run's training limits (validation computes
// losses; the diagnosis runs the validation's batches).
struct LoadedRun {
    LoadedRun(const std::string& run_dir, const std::string& checkpoint, const char* what,
              const std::string& device)
        : rc(run_checkpoint(run_dir, checkpoint, what)), ctx(device),
          config(io::checkpoint_config(rc.checkpoint)),
          net(ctx, config, train::training_limits(rc.options)) {
        io::load_trained_weights(ctx, net, rc.checkpoint);
    }
    RunCheckpoint rc;
    Context ctx;
    net::ModelConfig config;
    net::GCRayNet net;
};

// `--validate DIR`: the run's validation on the EMA weights of its checkpoint, with the run's
// own options (held-out scenes, views, sampler steps), printed as the log's JSON line.
int validate_run(const std::string& run_dir, const std::string& checkpoint,
                 const std::string& device) {
    LoadedRun run(run_dir, checkpoint, "validate", device);
    const RunCheckpoint& rc = run.rc;
    std::cerr << "validating " << rc.checkpoint << "\n";
    const train::ValidateFn validate = train::make_validation(run.ctx, run.config, rc.options);
    train::ValRecord r = validate(run.ctx, run.net);
    r.step = rc.step;
    std::cout << train::to_json_line(r) << "\n";
    return kExitOk;
}

// `--diagnose DIR`: where the checkpoint's poses fail (train/diagnosis.hpp), on the run's
// validation split: Markdown on stdout, the JSON to --out when given (written atomically).
int diagnose_run(const std::string& run_dir, const std::string& checkpoint, const std::string& out,
                 const std::string& device) {
    LoadedRun run(run_dir, checkpoint, "diagnose", device);
    const RunCheckpoint& rc = run.rc;
    const io::TrainingData held =
        train::load_split(run.ctx, rc.options, run.config, "val", std::cerr);
    std::cerr << "diagnosing " << rc.checkpoint << " (step " << rc.step << ") on "
              << held.scenes.size() << " held-out scenes\n";
    const train::Diagnosis d = train::diagnose(run.ctx, run.net, held.scenes, rc.options,
                                               train::DiagnosisOptions{}, std::cerr);
    if (!out.empty()) {
        nlohmann::json j = train::diagnosis_json(d);
        j["checkpoint"] = rc.checkpoint;
        j["step"] = rc.step;
        io::write_file_atomic(out, j.dump(1) + "\n");
    }
    std::cout << "Diagnosis of " << rc.checkpoint << " (step " << rc.step << "), "
              << held.scenes.size() << " held-out scenes, one fixed subset per scene and N.\n\n"
              << train::diagnosis_markdown(d);
    return kExitOk;
}

// `--export DIR --out OUT`: what `weights/` ships (issue 9 item 9), from the run's last intact
// checkpoint: the EMA weights, the config they load with, and the run's provenance.
int export_run(const std::string& run_dir, const std::string& out, bool f16, bool overwrite,
               const std::string& device) {
    namespace fs = std::filesystem;
    const auto checkpoint = io::latest_train_checkpoint(run_dir);
    if (!checkpoint)
        throw InvalidArgument(run_dir + ": no checkpoint to export");
    const io::TrainCheckpoint ck =
        io::check_train_checkpoint(io::read_safetensors(checkpoint->string()));
    const std::int64_t step = ck.step;
    // The training time so far, for --init-from and the record.
    const double time_s = nlohmann::json::parse(ck.train_json).value("time_s", 0.0);
    Context ctx(device);
    const net::ModelConfig config = io::checkpoint_config(checkpoint->string());
    net::GCRayNet net(ctx, config, net::Limits{1, 1, 1});
    io::load_trained_weights(ctx, net, checkpoint->string()); // the EMA
    io::write_folder_atomic(out, overwrite, [&](const fs::path& temp) {
        io::save_weights(ctx, net, (temp / "weights.safetensors").string(), f16,
                         {{"step", std::to_string(step)},
                          {"time_s", std::to_string(time_s)},
                          {"checkpoint", fs::path(*checkpoint).filename().string()}});
        io::write_file_atomic((temp / "config.json").string(), net::config_to_json(config));
        for (const char* name : {"options.json", "log.jsonl", "curves.png"})
            if (fs::exists(fs::path(run_dir) / name))
                fs::copy_file(fs::path(run_dir) / name, temp / name);
    });
    std::fprintf(stderr, "exported step %lld of %s (EMA, %s) to %s (%.1f MB of weights)\n",
                 static_cast<long long>(step), run_dir.c_str(), f16 ? "f16" : "f32", out.c_str(),
                 static_cast<double>(fs::file_size(fs::path(out) / "weights.safetensors")) / 1e6);
    return kExitOk;
}

} // namespace

int run_train(const std::vector<std::string>& args) {
    // Output may go through a pipe that dies first (`... | tee log` stopped at a session's end):
    // ignore SIGPIPE from the start, so messages before the training loop cannot kill the run
    // either (train::install_stop_handlers does the same for the loop).
    std::signal(SIGPIPE, SIG_IGN);
    const Options opt(args,
                      {"help", "no-sdf-condition", "no-surface-loss", "no-textures", "prepare-only",
                       "f16", "overwrite"},
                      {"config",       "run",
                       "resume",       "data",
                       "train-scenes", "val-scenes",
                       "steps",        "hours",
                       "stop-at-step", "batch",
                       "views",        "lr",
                       "warmup",       "seed",
                       "ema-decay",    "validate-every",
                       "val-steps",    "checkpoint-minutes",
                       "keep-last",    "log-every",
                       "render-size",  "prepare-worker",
                       "curriculum",   "validate",
                       "diagnose",     "checkpoint",
                       "export",       "out",
                       "init-from",    "device"});
    if (opt.has("help")) {
        std::fputs(kHelp, stdout);
        return kExitOk;
    }
    if (opt.has("checkpoint") && !opt.has("validate") && !opt.has("diagnose"))
        throw UsageError("--checkpoint goes with --validate or --diagnose");
    if (opt.has("out") && !opt.has("export") && !opt.has("diagnose"))
        throw UsageError("--out goes with --export or --diagnose");
    if ((opt.has("f16") || opt.has("overwrite")) && !opt.has("export"))
        throw UsageError("--f16 and --overwrite go with --export");
    if (opt.has("validate"))
        return validate_run(opt.get("validate"), opt.get("checkpoint"), opt.get("device"));
    if (opt.has("diagnose"))
        return diagnose_run(opt.get("diagnose"), opt.get("checkpoint"), opt.get("out"),
                            opt.get("device"));
    if (opt.has("export")) {
        if (!opt.has("out"))
            throw UsageError("--export DIR needs --out WEIGHTS_DIR");
        return export_run(opt.get("export"), opt.get("out"), opt.has("f16"), opt.has("overwrite"),
                          opt.get("device"));
    }
    train::TrainerSetup setup;
    setup.resume = opt.has("resume");
    if (setup.resume == opt.has("run") && !(opt.has("prepare-only") && !setup.resume))
        throw UsageError("give either --run DIR (a new run) or --resume DIR");
    setup.run_dir = setup.resume ? opt.get("resume") : opt.get("run");
    if (setup.resume) {
        for (const char* fixed : {"config",          "data",         "render-size",
                                  "no-textures",     "prepare-only", "curriculum",
                                  "train-scenes",    "val-scenes",   "steps",
                                  "batch",           "views",        "lr",
                                  "warmup",          "seed",         "ema-decay",
                                  "validate-every",  "val-steps",    "no-sdf-condition",
                                  "no-surface-loss", "init-from"})
            if (opt.has(fixed))
                throw UsageError(std::string("--") + fixed +
                                 " cannot change on --resume (the run keeps its options)");
        setup.resume_hours = opt.get_double("hours", -1);
        setup.resume_stop_at_step = opt.get_int("stop-at-step", -1);
    } else {
        if (!opt.has("config"))
            throw UsageError("--config FILE.toml is required for a new run");
        setup.config = net::load_config_toml(opt.get("config"));
        train::TrainOptions& o = setup.options;
        o.data_dir = opt.get("data", o.data_dir);
        o.train_scenes = static_cast<int>(opt.get_int("train-scenes", o.train_scenes));
        o.val_scenes = static_cast<int>(opt.get_int("val-scenes", o.val_scenes));
        o.steps = static_cast<int>(opt.get_int("steps", o.steps));
        o.hours = opt.get_double("hours", o.hours);
        o.stop_at_step = opt.get_int("stop-at-step", o.stop_at_step);
        o.batch = static_cast<int>(opt.get_int("batch", o.batch));
        if (opt.has("views"))
            parse_views(opt.get("views"), o);
        o.lr = static_cast<float>(opt.get_double("lr", o.lr));
        o.warmup_steps = static_cast<int>(opt.get_int("warmup", o.warmup_steps));
        o.seed = static_cast<std::uint64_t>(opt.get_int("seed", static_cast<long>(o.seed)));
        o.ema_decay = static_cast<float>(opt.get_double("ema-decay", o.ema_decay));
        o.validate_every = static_cast<int>(opt.get_int("validate-every", o.validate_every));
        o.val_sampler_steps = static_cast<int>(opt.get_int("val-steps", o.val_sampler_steps));
        o.checkpoint_minutes = opt.get_double("checkpoint-minutes", o.checkpoint_minutes);
        o.keep_last = static_cast<int>(opt.get_int("keep-last", o.keep_last));
        o.log_every = static_cast<int>(opt.get_int("log-every", o.log_every));
        o.no_sdf_condition = opt.has("no-sdf-condition");
        o.no_surface_loss = opt.has("no-surface-loss");
        o.solid_textures = !opt.has("no-textures");
        if (opt.has("curriculum")) {
            const std::string c = opt.get("curriculum");
            const std::size_t colon = c.find(':');
            try {
                o.curriculum_steps = std::stoi(c.substr(0, colon));
                if (colon != std::string::npos)
                    o.curriculum_start_deg = std::stod(c.substr(colon + 1));
            } catch (const std::exception&) {
                throw UsageError("--curriculum needs K or K:DEG, got '" + c + "'");
            }
        }
        o.render_size = static_cast<int>(opt.get_int("render-size", o.render_size));
        if (opt.has("init-from")) {
            // The step the weights were saved at (every gcray train weights file has it) and
            // the training time (--export adds it; a run's own weights.safetensors lacks it).
            o.init_from = io::trained_weights_file(opt.get("init-from"));
            const auto meta = io::read_safetensors(o.init_from).metadata();
            const auto step = meta.find("step");
            const auto time = meta.find("time_s");
            try {
                if (step == meta.end())
                    throw std::invalid_argument("no step");
                o.init_step = std::stoll(step->second);
                o.init_time_s = time == meta.end() ? 0.0 : std::stod(time->second);
            } catch (const std::exception&) {
                throw InvalidArgument(o.init_from + ": no readable \"step\" (and \"time_s\") in "
                                                    "its metadata (not written by gcray train)");
            }
        }
        try {
            o.validate();
        } catch (const InvalidArgument& e) {
            throw UsageError(e.what());
        }
    }
    if (opt.has("prepare-only")) {
        if (setup.resume)
            throw UsageError("--prepare-only renders the data of a new run's options");
        Context ctx(opt.get("device"));
        const net::ModelConfig config = train::apply_ablations(setup.config, setup.options);
        int worker = 0, workers = 1;
        if (opt.has("prepare-worker")) {
            const std::string w = opt.get("prepare-worker");
            const std::size_t slash = w.find('/');
            try {
                worker = std::stoi(w.substr(0, slash));
                workers = slash == std::string::npos ? 0 : std::stoi(w.substr(slash + 1));
            } catch (const std::exception&) {
                workers = 0;
            }
            if (workers < 1 || worker < 0 || worker >= workers)
                throw UsageError("--prepare-worker must be I/W with 0 <= I < W, got '" + w + "'");
        }
        for (const char* split : {"train", "val"})
            train::prepare_split(ctx, setup.options, config, split, std::cerr, worker, workers);
        std::cerr << "data ready in " << setup.options.data_dir << "\n";
        return kExitOk;
    }
    setup.progress_bar = isatty(STDERR_FILENO) != 0;
    setup.make_validation = train::make_validation;
    Context ctx(opt.get("device"));
    std::cerr << "device: " << ctx.device().name << "\n";
    train::run_training(ctx, setup);
    return kExitOk;
}

} // namespace gcray::cli
