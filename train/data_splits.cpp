// Rendering and loading the run's data splits (data_splits.hpp).
#include "train/data_splits.hpp"

#include "runtime/error.hpp"

#include <filesystem>
#include <ostream>

namespace gcray::train {

io::TrainingData load_split(Context& ctx, const TrainOptions& o, const net::ModelConfig& c,
                            const std::string& split, std::ostream& out) {
    if (split != "train" && split != "val")
        throw InvalidArgument("load_split: the split must be \"train\" or \"val\"");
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
    const std::filesystem::path folder = std::filesystem::path(o.data_dir) / split;
    p.progress = [&](int done, int total, double rate) {
        if (rate > 0)
            out << "data: " << folder.string() << ": shard " << done << "/" << total << " (" << rate
                << " scenes/s)\n"
                << std::flush;
    };
    io::prepare_training_data(ctx, folder, p);
    return io::load_training_data(folder, p.scenes);
}

} // namespace gcray::train
