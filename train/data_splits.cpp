// Rendering and loading the run's data splits (data_splits.hpp).
#include "train/data_splits.hpp"

#include "runtime/error.hpp"

#include <filesystem>
#include <ostream>

namespace gcray::train {

namespace {

std::filesystem::path split_folder(const TrainOptions& o, const std::string& split) {
    return std::filesystem::path(o.data_dir) / split;
}

io::PrepareOptions prepare_options(const TrainOptions& o, const net::ModelConfig& c,
                                   const std::string& split, std::ostream& out) {
    if (split != "train" && split != "val")
        throw InvalidArgument("data split: the split must be \"train\" or \"val\"");
    io::PrepareOptions p;
    p.split = split;
    p.first_seed = split == "train" ? 0 : o.val_first_seed;
    p.scenes = split == "train" ? o.train_scenes : o.val_scenes;
    p.shard_size = 500;
    p.views = o.scene_views;
    p.source.image_size = c.image_size;
    p.source.patch = c.patch;
    p.source.render_size = o.render_size;
    p.source.solid_textures = o.solid_textures;
    const std::filesystem::path folder = split_folder(o, split);
    p.progress = [&out, folder](int done, int total, double rate) {
        if (rate > 0)
            out << "data: " << folder.string() << ": shard " << done << "/" << total << " (" << rate
                << " scenes/s)\n"
                << std::flush;
    };
    return p;
}

} // namespace

void prepare_split(Context& ctx, const TrainOptions& o, const net::ModelConfig& c,
                   const std::string& split, std::ostream& out, int worker, int workers) {
    io::PrepareOptions p = prepare_options(o, c, split, out);
    p.worker = worker;
    p.workers = workers;
    io::prepare_training_data(ctx, split_folder(o, split), p);
}

io::TrainingData load_split(Context& ctx, const TrainOptions& o, const net::ModelConfig& c,
                            const std::string& split, std::ostream& out) {
    const io::PrepareOptions p = prepare_options(o, c, split, out);
    io::prepare_training_data(ctx, split_folder(o, split), p);
    return io::load_training_data(split_folder(o, split), p.scenes);
}

} // namespace gcray::train
