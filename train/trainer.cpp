// The training loop (trainer.hpp).
#include "train/trainer.hpp"

#include "io/atomic_file.hpp"
#include "io/checkpoint.hpp"
#include "io/train_checkpoint.hpp"
#include "io/training_shards.hpp"
#include "runtime/error.hpp"
#include "runtime/ops/elementwise.hpp"
#include "runtime/step_io.hpp"
#include "train/batch_source.hpp"
#include "train/curves_png.hpp"
#include "train/data_splits.hpp"
#include "train/stop_signal.hpp"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <future>
#include <iostream>

namespace gcray::train {

namespace {

using json = nlohmann::json;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
}

std::string duration_text(double s) {
    char buf[32];
    const long total = static_cast<long>(std::max(0.0, s));
    std::snprintf(buf, sizeof buf, "%ldh%02ldm%02lds", total / 3600, (total / 60) % 60, total % 60);
    return buf;
}

struct Interval {
    int steps = 0;
    std::array<double, 5> loss{};
    double grad_norm = 0, step_s = 0, data_ms = 0, wait_ms = 0;
};

struct Prepared {
    net::HostBatch batch;
    double build_ms = 0;
};

} // namespace

net::Limits training_limits(const TrainOptions& options) {
    net::Limits limits;
    limits.batch = options.batch;
    limits.sdf_points = options.examples.sdf_points();
    limits.eik_points = options.examples.eik_points();
    return limits;
}

TrainResult run_training(Context& ctx, const TrainerSetup& setup) {
    std::ostream& out = setup.out ? *setup.out : std::cerr;
    const fs::path& run = setup.run_dir;
    install_stop_handlers();

    // The run's options and config: fresh from the setup, or the stored ones on resume.
    TrainOptions options = setup.options;
    net::ModelConfig config;
    std::optional<std::string> resume_from;
    if (setup.resume) {
        const fs::path opt_path = run / "options.json";
        if (!fs::exists(opt_path))
            throw InvalidArgument(run.string() + ": no training run to resume (options.json is "
                                                 "missing)");
        options = options_from_json(io::read_file_bytes(opt_path.string()), opt_path.string());
        if (setup.resume_hours >= 0)
            options.hours = setup.resume_hours;
        if (setup.resume_stop_at_step >= 0)
            options.stop_at_step = setup.resume_stop_at_step;
        options.validate(); // the replaced budgets too
        const std::optional<fs::path> latest = io::latest_train_checkpoint(run);
        if (!latest)
            throw InvalidArgument(run.string() + ": no checkpoint to resume from");
        resume_from = latest->string();
        config = io::checkpoint_config(*resume_from);
        // The run's recorded config must be the checkpoint's: a checkpoint copied in from another
        // run is refused, naming what differs.
        const fs::path config_path = run / "config.json";
        const net::ModelConfig recorded =
            net::config_from_json(io::read_file_bytes(config_path.string()), config_path.string());
        const std::vector<std::string> diff = net::config_differences(config, recorded);
        if (!diff.empty()) {
            std::string what;
            for (const std::string& key : diff)
                what += (what.empty() ? "" : "; ") + key + " is " + net::config_value(config, key) +
                        " in the checkpoint, " + net::config_value(recorded, key) + " in " +
                        config_path.string();
            throw InvalidArgument(*resume_from + ": config mismatch: " + what);
        }
    } else {
        options.validate();
        if (io::latest_train_checkpoint(run))
            throw InvalidArgument(run.string() + ": already holds a training run (resume it with "
                                                 "--resume, or choose another folder)");
        config = apply_ablations(setup.config, options);
        fs::create_directories(run);
        io::write_file_atomic((run / "options.json").string(), options_to_json(options) + "\n");
        io::write_file_atomic((run / "config.json").string(), net::config_to_json(config) + "\n");
    }

    if (options.n_max > config.max_views)
        throw InvalidArgument("training options: n_max " + std::to_string(options.n_max) +
                              " exceeds the config's max_views " +
                              std::to_string(config.max_views) + " (--views)");
    const io::TrainingData train_data = load_split(ctx, options, config, "train", out);
    const BatchSource batches(train_data.scenes, options, config);
    out << "data: " << train_data.scenes.size() << " training scenes (seeds "
        << train_data.first_seed << "..)\n";

    net::GCRayNet net(ctx, config, training_limits(options));
    net.initialize(options.seed);
    const Tensor& params = net.store().params_flat();
    Tensor ema = ctx.tensor({static_cast<std::int64_t>(params.numel())}, DType::f32, "ema");
    Tensor backup = ctx.tensor({static_cast<std::int64_t>(params.numel())}, DType::f32, "backup");
    ops::copy(ctx, ema, params);

    std::int64_t step = 0;
    double time_before = 0; // training wall time of earlier sessions
    if (resume_from) {
        const io::TrainCheckpoint ck = io::load_train_checkpoint(ctx, net, ema, *resume_from);
        step = ck.step;
        const json state = json::parse(ck.train_json);
        time_before = state.value("time_s", 0.0);
        out << "resume: " << *resume_from << " (step " << step << ", " << duration_text(time_before)
            << " trained)\n";
    } else if (!options.init_from.empty()) {
        io::load_trained_weights(ctx, net, options.init_from);
        ops::copy(ctx, ema, params);
        step = options.init_step;
        time_before = options.init_time_s;
        out << "init: parameters and EMA from " << options.init_from << " (step " << step << ", "
            << duration_text(time_before)
            << " trained); AdamW's moments start at zero (not the original run's)\n";
    }
    RunLog log(run, resume_from ? step : -1);
    const std::string title = config.name + (options.no_sdf_condition ? " no-sdf-condition" : "") +
                              (options.no_surface_loss ? " no-surface-loss" : "");

    ValidateFn validate;
    if (setup.make_validation && options.validate_every > 0)
        validate = setup.make_validation(ctx, config, options);

    const Clock::time_point start = Clock::now();
    auto time_s = [&] { return time_before + seconds_since(start); };
    Clock::time_point last_checkpoint = Clock::now();
    TrainResult result;

    auto checkpoint = [&]() {
        const json state = {{"time_s", time_s()},
                            {"options", json::parse(options_to_json(options))}};
        io::TrainCheckpoint ck;
        ck.step = step;
        ck.train_json = state.dump();
        result.checkpoint =
            io::save_train_checkpoint(ctx, net, ema, ck, run, options.keep_last).string();
        // The shippable weights: the EMA, as a plain weights file.
        ops::copy(ctx, backup, params);
        ops::copy(ctx, params, ema);
        io::save_weights(ctx, net, (run / "weights.safetensors").string(), false,
                         {{"step", std::to_string(step)}});
        ops::copy(ctx, params, backup);
        ctx.finish();
        last_checkpoint = Clock::now();
    };
    auto run_validation = [&]() {
        if (!validate)
            return;
        ops::copy(ctx, backup, params);
        ops::copy(ctx, params, ema);
        const Clock::time_point t0 = Clock::now();
        ValRecord r = validate(ctx, net);
        ops::copy(ctx, params, backup);
        ctx.finish();
        r.step = step;
        r.time_s = time_s();
        r.wall_s = seconds_since(t0);
        if (stop_requested())
            return; // cut short: not a measurement
        log.add(r);
        std::string line = "val step " + std::to_string(step) + ":";
        for (const ValAtN& v : r.per_n) {
            char buf[128];
            std::snprintf(buf, sizeof buf,
                          " N=%d rot@15 %.3f @30 %.3f (median %.0f deg) trans@0.1 %.3f", v.n,
                          v.rotation, v.rotation_30, v.rotation_median_deg, v.translation);
            line += buf;
        }
        if (r.loss_diff >= 0) {
            char buf[64];
            std::snprintf(buf, sizeof buf, " L_diff %.4f L_sdf %.4f", r.loss_diff, r.loss_sdf);
            line += buf;
        }
        if (r.f_score_05 >= 0) {
            char buf[64];
            std::snprintf(buf, sizeof buf, " F@0.05 %.3f", r.f_score_05);
            line += buf;
        }
        out << (setup.progress_bar ? "\r\033[K" : "") << line << " (" << r.wall_s << " s)\n";
        write_curves_png((run / "curves.png").string(), log, title);
    };

    auto launch = [&](std::int64_t k) {
        return std::async(std::launch::async, [&batches, k] {
            const Clock::time_point t0 = Clock::now();
            Prepared p{batches.batch(k), 0};
            p.build_ms = 1e3 * seconds_since(t0);
            return p;
        });
    };

    StepIO io(ctx);
    Interval acc;
    std::future<Prepared> next;
    // The last step of this leg: the schedule's end, or the step budget before it (the schedule,
    // and so the learning rates, still run to options.steps).
    const std::int64_t last = options.stop_at_step > 0 ? options.stop_at_step : options.steps;
    if (step < last)
        next = launch(step + 1);
    result.outcome = last < options.steps ? TrainOutcome::step_budget : TrainOutcome::finished;
    while (step < last) {
        if (stop_requested()) {
            result.outcome = TrainOutcome::stopped;
            break;
        }
        if (options.hours > 0 && time_s() >= options.hours * 3600.0) {
            result.outcome = TrainOutcome::budget;
            break;
        }
        const Clock::time_point t0 = Clock::now();
        Prepared prepared = next.get();
        const double wait_ms = 1e3 * seconds_since(t0);
        ++step;
        if (step < last)
            next = launch(step + 1);
        const net::BatchSize s = prepared.batch.size;

        io.reset();
        net::stage_batch(io, net.inputs(s), prepared.batch);
        nn::AdamWSettings adam;
        adam.lr = learning_rate(options, static_cast<int>(step));
        adam.weight_decay = options.weight_decay;
        adam.max_grad_norm = options.max_grad_norm;
        // AdamW's bias correction counts its own steps: from init_step when the moments were
        // started at zero from trained weights.
        net.train_step(ctx, s, adam, static_cast<int>(step - options.init_step));
        const float decay = std::min(options.ema_decay,
                                     static_cast<float>(1 + step) / static_cast<float>(10 + step));
        ops::axpby(ctx, ema, decay, ema, 1.0f - decay, params);
        const std::size_t loss_h = io.download(net.losses());
        const std::size_t norm_h = io.download(net.optimizer().grad_norm_squared());
        io.wait();
        const std::vector<float>& loss = io.result(loss_h);
        if (!std::isfinite(loss[net::kLossTotal]))
            throw InvalidArgument("training diverged: the loss is not finite at step " +
                                  std::to_string(step) + " (the last checkpoint is kept)");
        if (setup.on_step)
            setup.on_step(step, loss);
        for (int k = 0; k < 5; ++k)
            acc.loss[static_cast<std::size_t>(k)] += loss[static_cast<std::size_t>(k)];
        acc.grad_norm += std::sqrt(static_cast<double>(io.result(norm_h)[0]));
        acc.step_s += seconds_since(t0);
        acc.data_ms += prepared.build_ms;
        acc.wait_ms += wait_ms;
        ++acc.steps;

        if (step % options.log_every == 0 || step == last) {
            TrainRecord r;
            r.step = step;
            r.time_s = time_s();
            r.lr = adam.lr;
            for (int k = 0; k < 5; ++k)
                r.loss[static_cast<std::size_t>(k)] =
                    acc.loss[static_cast<std::size_t>(k)] / acc.steps;
            r.grad_norm = acc.grad_norm / acc.steps;
            r.step_ms = 1e3 * acc.step_s / acc.steps;
            r.steps_per_s = acc.steps / acc.step_s;
            r.data_ms = acc.data_ms / acc.steps;
            r.wait_ms = acc.wait_ms / acc.steps;
            log.add(r);
            double remaining = static_cast<double>(last - step) / std::max(1e-9, r.steps_per_s);
            if (options.hours > 0)
                remaining = std::min(remaining, options.hours * 3600.0 - r.time_s);
            char line[256];
            std::snprintf(line, sizeof line,
                          "step %lld/%d %5.1f%% loss %.4f (diff %.4f sdf %.4f eik %.4f surf %.4f) "
                          "lr %.2e %.2f it/s ETA %s",
                          static_cast<long long>(step), options.steps,
                          100.0 * static_cast<double>(step) / options.steps, r.loss[4], r.loss[0],
                          r.loss[1], r.loss[2], r.loss[3], r.lr, r.steps_per_s,
                          duration_text(remaining).c_str());
            if (setup.progress_bar)
                out << "\r\033[K" << line << std::flush;
            else
                out << line << "\n" << std::flush;
            write_curves_png((run / "curves.png").string(), log, title);
            acc = Interval{};
        }
        if (options.validate_every > 0 && step % options.validate_every == 0)
            run_validation();
        if (seconds_since(last_checkpoint) >= 60.0 * options.checkpoint_minutes)
            checkpoint();
    }
    if (next.valid())
        next.wait();
    // The end of a run (finished or out of time) is always measured; a signal cuts it short.
    if (result.outcome != TrainOutcome::stopped && options.validate_every > 0 &&
        step % options.validate_every != 0)
        run_validation();
    checkpoint();
    if (setup.progress_bar)
        out << "\n";
    const char* why = result.outcome == TrainOutcome::finished      ? "finished"
                      : result.outcome == TrainOutcome::budget      ? "time budget reached"
                      : result.outcome == TrainOutcome::step_budget ? "step budget reached"
                                                                    : "stopped by signal";
    out << "train: " << why << " at step " << step << " after " << duration_text(time_s())
        << "; checkpoint " << result.checkpoint << "\n";
    result.step = step;
    result.time_s = time_s();
    return result;
}

} // namespace gcray::train
