// The tuning database: the parser round-trips files (comments included), rejects malformed
// input naming file:line, rewrites one entry in place, writes files atomically; GEMM parameter
// lookup prefers the user file over the shipped one over the built-in table, and unknown devices
// get the built-in defaults. No timing is asserted anywhere.
#include "runtime/ops/gemm_tuning.hpp"
#include "runtime/tunables.hpp"
#include "runtime/tuning_db.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include <unistd.h>

using namespace gcray;
namespace fs = std::filesystem;

namespace {

const char* const kSample = "# a comment\n"
                            "gcray-tuning 1\n"
                            "\n"
                            "# tuned: 2025-01-01 somewhere\n"
                            "gemm | pocl | pthread-test-CPU | * | mr=6 vw=8 nv=2\n"
                            "   # indented comment\n"
                            "gemm | pocl | pthread-test-CPU | 9.9 | mr=4 vw=8 nv=3 group_m=-0\n"
                            "gemm | nvidia | A GPU name with spaces | 550.1 | tiled=1 mwg=64\n";

std::shared_ptr<const TuningDb> db_of(const std::string& text, const std::string& name) {
    return std::make_shared<const TuningDb>(TuningDb::parse(text, name));
}

// A PoCL CPU device description with the given name (no OpenCL handles; lookups only).
DeviceInfo fake_cpu(const std::string& name, const std::string& driver = "3.1") {
    DeviceInfo d;
    d.platform_name = "Portable Computing Language";
    d.vendor = "AuthenticAMD";
    d.name = name;
    d.driver_version = driver;
    d.type = CL_DEVICE_TYPE_CPU;
    return d;
}

// Expects parse() to throw InvalidArgument whose message names `where` and contains `what`.
void expect_rejected(const std::string& text, const std::string& where, const std::string& what) {
    try {
        TuningDb::parse(text, "t.tuning");
        ADD_FAILURE() << "accepted:\n" << text;
    } catch (const InvalidArgument& e) {
        const std::string msg = e.what();
        EXPECT_NE(msg.find(where), std::string::npos) << msg;
        EXPECT_NE(msg.find(what), std::string::npos) << msg;
    }
}

std::string temp_path(const std::string& stem) {
    return (fs::temp_directory_path() /
            (stem + "." + std::to_string(static_cast<long>(::getpid())) + ".tuning"))
        .string();
}

void write_text(const std::string& path, const std::string& text) {
    std::ofstream(path, std::ios::binary) << text;
}

std::string read_text(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

// Sets an environment variable for one scope, restoring the old value after.
class ScopedEnv {
  public:
    ScopedEnv(const char* name, const std::string& value) : name_(name) {
        if (const char* old = std::getenv(name)) {
            had_ = true;
            old_ = old;
        }
        ::setenv(name, value.c_str(), 1);
    }
    ~ScopedEnv() {
        if (had_)
            ::setenv(name_, old_.c_str(), 1);
        else
            ::unsetenv(name_);
    }
    ScopedEnv(const ScopedEnv&) = delete;
    ScopedEnv& operator=(const ScopedEnv&) = delete;

  private:
    const char* name_;
    bool had_ = false;
    std::string old_;
};

} // namespace

TEST(TuningDb, ParsesEntriesAndRoundTripsText) {
    const TuningDb db = TuningDb::parse(kSample, "sample.tuning");
    ASSERT_EQ(db.entries().size(), 3u);
    const TuningEntry& e = db.entries()[0];
    EXPECT_EQ(e.op, "gemm");
    EXPECT_EQ(e.vendor, "pocl");
    EXPECT_EQ(e.device, "pthread-test-CPU");
    EXPECT_EQ(e.driver, "*");
    EXPECT_EQ(e.origin, "sample.tuning:5");
    const std::vector<std::pair<std::string, long>> fields = {{"mr", 6}, {"vw", 8}, {"nv", 2}};
    EXPECT_EQ(e.fields, fields);
    EXPECT_EQ(db.entries()[1].fields.back(), (std::pair<std::string, long>("group_m", 0)));
    EXPECT_EQ(db.entries()[2].device, "A GPU name with spaces");

    // Comments, blank lines and entries come back as they were (entries in canonical spacing,
    // which the sample already uses apart from "-0").
    const std::string text = db.text();
    const TuningDb again = TuningDb::parse(text, "again");
    ASSERT_EQ(again.entries().size(), db.entries().size());
    for (std::size_t i = 0; i < db.entries().size(); ++i) {
        EXPECT_EQ(again.entries()[i].device, db.entries()[i].device);
        EXPECT_EQ(again.entries()[i].fields, db.entries()[i].fields);
    }
    EXPECT_EQ(again.text(), text);
    EXPECT_NE(text.find("   # indented comment\n"), std::string::npos);
    EXPECT_EQ(text.rfind("# a comment\ngcray-tuning 1\n\n# tuned: 2025-01-01 somewhere\n", 0), 0u);
}

TEST(TuningDb, AcceptsEmptyAndCommentOnlyText) {
    EXPECT_TRUE(TuningDb::parse("", "empty").entries().empty());
    EXPECT_TRUE(TuningDb::parse("# nothing yet\n\n", "c").entries().empty());
    EXPECT_TRUE(TuningDb::parse("gcray-tuning 1\r\n", "crlf").entries().empty());
}

TEST(TuningDb, RejectsMalformedInputNamingFileAndLine) {
    const std::string h = "gcray-tuning 1\n";
    expect_rejected("gemm | pocl | d | * | mr=6\n", "t.tuning:1", "header");
    expect_rejected("gcray-tuning 2\n", "t.tuning:1", "header");
    expect_rejected(h + h, "t.tuning:2", "second header");
    expect_rejected(h + "# c\ngemm | pocl | d | mr=6\n", "t.tuning:3", "5 fields");
    expect_rejected(h + "gemm | pocl | d | * | mr=6 | x\n", "t.tuning:2", "5 fields");
    expect_rejected(h + "gemm | pocl |  | * | mr=6\n", "t.tuning:2", "must not be empty");
    expect_rejected(h + "gemm | pocl | d | * |\n", "t.tuning:2", "no key=value");
    expect_rejected(h + "gemm | pocl | d | * | mr\n", "t.tuning:2", "not key=value");
    expect_rejected(h + "gemm | pocl | d | * | mr=six\n", "t.tuning:2", "decimal integer");
    expect_rejected(h + "gemm | pocl | d | * | mr=6.0\n", "t.tuning:2", "decimal integer");
    expect_rejected(h + "gemm | pocl | d | * | mr=\n", "t.tuning:2", "decimal integer");
    expect_rejected(h + "gemm | pocl | d | * | mr=99999999999\n", "t.tuning:2", "decimal");
    expect_rejected(h + "gemm | pocl | d | * | MR=6\n", "t.tuning:2", "bad field name");
    expect_rejected(h + "gemm | pocl | d | * | mr=6 mr=7\n", "t.tuning:2", "given twice");
    expect_rejected(h + "gemm | pocl | d | * | mr=6\n\ngemm | pocl | d | * | mr=7\n", "t.tuning:4",
                    "first at t.tuning:2");
}

TEST(TuningDb, LoadNamesAnUnreadableFile) {
    const std::string missing = temp_path("gcray-missing");
    fs::remove(missing);
    try {
        TuningDb::load(missing);
        FAIL() << "expected InvalidArgument";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
    }
}

TEST(TuningDb, FindPrefersTheExactDriverOverAny) {
    const TuningDb db = TuningDb::parse(kSample, "s");
    const TuningEntry* any = db.find("gemm", "pocl", "pthread-test-CPU", "1.0");
    ASSERT_NE(any, nullptr);
    EXPECT_EQ(any->driver, "*");
    const TuningEntry* exact = db.find("gemm", "pocl", "pthread-test-CPU", "9.9");
    ASSERT_NE(exact, nullptr);
    EXPECT_EQ(exact->driver, "9.9");
    EXPECT_EQ(db.find("gemm", "intel", "pthread-test-CPU", "1.0"), nullptr); // vendor differs
    EXPECT_EQ(db.find("gemm", "pocl", "pthread-test", "1.0"), nullptr);      // names are exact
    EXPECT_EQ(db.find("softmax", "pocl", "pthread-test-CPU", "1.0"), nullptr);
    EXPECT_EQ(db.find("gemm", "nvidia", "A GPU name with spaces", "1.0"), nullptr);
}

TEST(TuningDb, UpsertReplacesOneEntryInPlaceAndKeepsEverythingElse) {
    TuningDb db = TuningDb::parse(kSample, "s");
    TuningEntry e{"gemm", "pocl", "pthread-test-CPU", "*", {{"mr", 8}, {"nv", 1}}, ""};
    db.upsert(e, {"2025-02-02 again", "ratio 0.9"});
    ASSERT_EQ(db.entries().size(), 3u);
    EXPECT_EQ(db.entries()[0].fields, e.fields);
    const std::string text = db.text();
    EXPECT_EQ(text.find("2025-01-01"), std::string::npos) << text; // its old note went with it
    EXPECT_NE(text.find("# a comment\ngcray-tuning 1\n\n# tuned: 2025-02-02 again\n# tuned: "
                        "ratio 0.9\ngemm | pocl | pthread-test-CPU | * | mr=8 nv=1\n   #"),
              std::string::npos)
        << text;
    EXPECT_NE(text.find("| 9.9 | mr=4 vw=8 nv=3 group_m=0\n"), std::string::npos) << text;

    TuningEntry other{"gemm", "pocl", "pthread-other", "*", {{"mr", 4}}, ""};
    db.upsert(other, {"new"});
    EXPECT_EQ(db.entries().size(), 4u);
    const TuningDb again = TuningDb::parse(db.text(), "again");
    ASSERT_NE(again.find("gemm", "pocl", "pthread-other", "x"), nullptr);
    EXPECT_NE(db.text().find("\n\n# tuned: new\ngemm | pocl | pthread-other | * | mr=4\n"),
              std::string::npos)
        << db.text();
}

TEST(TuningDb, UpsertIntoAnEmptyDatabaseWritesTheHeader) {
    TuningDb db;
    db.upsert({"gemm", "pocl", "dev", "*", {{"mr", 6}}, ""}, {"n"});
    const std::string text = db.text();
    EXPECT_EQ(text.rfind("gcray-tuning 1\n", 0), 0u) << text;
    const TuningDb again = TuningDb::parse(text, "again");
    ASSERT_EQ(again.entries().size(), 1u);
    EXPECT_EQ(again.entries()[0].device, "dev");
}

TEST(TuningDb, RefusesNamesThatWouldNotReadBack) {
    TuningDb db;
    for (const char* bad : {"", "a|b", " lead", "trail ", "two\nlines"}) {
        EXPECT_THROW(db.upsert({"gemm", "pocl", bad, "*", {{"mr", 6}}, ""}, {}), InvalidArgument)
            << bad;
    }
    EXPECT_THROW(db.upsert({"gemm", "pocl", "d", "*", {}, ""}, {}), InvalidArgument);
    EXPECT_THROW(db.upsert({"#gemm", "pocl", "d", "*", {{"mr", 6}}, ""}, {}), InvalidArgument);
    // '#' inside a name is fine: only a line that starts with it is a comment.
    db.upsert({"gemm", "pocl", "GPU #2", "*", {{"mr", 6}}, ""}, {});
    EXPECT_NE(TuningDb::parse(db.text(), "t").find("gemm", "pocl", "GPU #2", "x"), nullptr);
    EXPECT_THROW(db.upsert({"gemm", "pocl", "d", "*", {{"mr", 6}}, ""}, {"two\nlines"}),
                 InvalidArgument);
    EXPECT_EQ(db.entries().size(), 1u);
}

TEST(TuningDb, WritesFilesAtomically) {
    const std::string path = temp_path("gcray-atomic");
    write_text(path, "old contents\n");
    write_file_atomically(path, "gcray-tuning 1\n");
    EXPECT_EQ(read_text(path), "gcray-tuning 1\n");
    for (const auto& f : fs::directory_iterator(fs::path(path).parent_path()))
        EXPECT_EQ(f.path().string().find(path + ".tmp"), std::string::npos) << f.path();
    fs::remove(path);
    EXPECT_THROW(write_file_atomically("/nonexistent-dir/x.tuning", "x"), InvalidArgument);
}

TEST(TuningDb, ShippedDatabaseParsesAndEveryGemmEntryIsValid) {
    const std::shared_ptr<const TuningDb> shipped = shipped_tuning();
    for (const TuningEntry& e : shipped->entries()) {
        if (e.op != "gemm")
            continue;
        ASSERT_EQ(e.vendor, "pocl") << "extend this test for other vendors: " << e.origin;
        const DeviceInfo d = fake_cpu(e.device, e.driver == "*" ? "any" : e.driver);
        EXPECT_NO_THROW(ops::gemm_params_from(d, {shipped})) << e.origin;
        EXPECT_EQ(find_tuning({shipped}, "gemm", d), &e);
    }
}

TEST(GemmTuning, UserEntryBeatsShippedBeatsBuiltIn) {
    const DeviceInfo d = fake_cpu("pthread-test-CPU");
    const ops::GemmParams builtin = ops::gemm_builtin_params(d);
    auto shipped =
        db_of("gcray-tuning 1\ngemm | pocl | pthread-test-CPU | * | mr=4 nv=3\n", "shipped");
    auto user = db_of("gcray-tuning 1\ngemm | pocl | pthread-test-CPU | * | mr=8 nv=1\n", "user");
    auto other = db_of("gcray-tuning 1\ngemm | pocl | pthread-other-CPU | * | mr=2\n", "other");

    const ops::GemmParams from_user = ops::gemm_params_from(d, {user, shipped});
    EXPECT_EQ(from_user.mr, 8);
    EXPECT_EQ(from_user.nv, 1);
    const ops::GemmParams from_shipped = ops::gemm_params_from(d, {other, shipped});
    EXPECT_EQ(from_shipped.mr, 4);
    EXPECT_EQ(from_shipped.nv, 3);
    // Fields an entry does not name keep the built-in values.
    EXPECT_EQ(from_shipped.vw, builtin.vw);
    EXPECT_EQ(from_shipped.l2_kib, builtin.l2_kib);
    const ops::GemmParams from_table = ops::gemm_params_from(d, {other});
    EXPECT_EQ(from_table.mr, builtin.mr);
    EXPECT_EQ(from_table.nv, builtin.nv);
}

TEST(GemmTuning, UnknownDevicesGetTheBuiltInDefaults) {
    const DeviceInfo d = fake_cpu("pthread-never-seen-CPU");
    const ops::GemmParams p = ops::gemm_params_from(d, {shipped_tuning()});
    const ops::GemmParams b = ops::gemm_builtin_params(d);
    EXPECT_EQ(ops::gemm_param_fields(p), ops::gemm_param_fields(b));
    EXPECT_EQ(p.tiled, 0);
    EXPECT_NO_THROW(ops::validate_gemm_params(p));
    // A GPU nobody tuned gets the tiled path.
    DeviceInfo gpu;
    gpu.platform_name = "Some Vendor OpenCL";
    gpu.name = "Some GPU";
    gpu.type = CL_DEVICE_TYPE_GPU;
    EXPECT_EQ(ops::gemm_params_from(gpu, {shipped_tuning()}).tiled, 1);
}

TEST(GemmTuning, BadEntryValuesNameTheirFileAndLine) {
    const DeviceInfo d = fake_cpu("dev");
    auto unknown = db_of("gcray-tuning 1\n\ngemm | pocl | dev | * | mr=6 flux=1\n", "u.tuning");
    auto invalid = db_of("gcray-tuning 1\ngemm | pocl | dev | * | vw=5\n", "v.tuning");
    for (const auto& [db, where, what] :
         {std::make_tuple(unknown, "u.tuning:3", "unknown gemm field 'flux'"),
          std::make_tuple(invalid, "v.tuning:2", "vw must be 4, 8 or 16")}) {
        try {
            ops::gemm_params_from(d, {db});
            ADD_FAILURE() << "accepted " << where;
        } catch (const InvalidArgument& e) {
            EXPECT_NE(std::string(e.what()).find(where), std::string::npos) << e.what();
            EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
        }
    }
}

TEST(GemmTuning, FieldNamesCoverWhatEntriesHold) {
    ops::GemmParams tiled;
    tiled.tiled = 1;
    for (ops::GemmParams q : {ops::GemmParams{}, tiled})
        for (const auto& f : ops::gemm_param_fields(q)) {
            const int* field = ops::gemm_param_field(q, f.first);
            ASSERT_NE(field, nullptr) << f.first;
            EXPECT_EQ(*field, f.second) << f.first;
        }
    ops::GemmParams p;
    EXPECT_EQ(ops::gemm_param_field(p, "nope"), nullptr);
    EXPECT_EQ(ops::gemm_param_field(p, "mr"), &p.mr);
}

TEST(GemmTuning, TheUserFileFromTheEnvironmentIsUsedAndCheckedStrictly) {
    Context& ctx = test::context();
    const DeviceInfo& dev = ctx.device();
    const std::string path = temp_path("gcray-user");
    // An entry for this very device, with parameters unlike any built-in default.
    TuningDb db;
    db.upsert({"gemm",
               vendor_family(dev),
               dev.name,
               "*",
               {{"tiled", 0}, {"mr", 3}, {"vw", 4}, {"nv", 3}, {"pack_a", 1}},
               ""},
              {"test"});
    write_file_atomically(path, db.text());
    {
        ScopedEnv env("GCRAY_TUNING_FILE", path);
        const ops::GemmParams p = ops::gemm_default_params(dev);
        EXPECT_EQ(p.mr, 3);
        EXPECT_EQ(p.vw, 4);
        EXPECT_EQ(p.nv, 3);
        EXPECT_EQ(p.pack_a, 1);
        EXPECT_EQ(ops::gemm_params_origin(dev), path + ":4"); // header, blank, note, entry
    }
    // A malformed user file is an error naming it, not a silent fall-back.
    const std::string bad = temp_path("gcray-user-bad");
    write_text(bad, "gcray-tuning 1\ngemm | pocl | broken\n");
    {
        ScopedEnv env("GCRAY_TUNING_FILE", bad);
        try {
            ops::gemm_default_params(dev);
            ADD_FAILURE() << "a malformed GCRAY_TUNING_FILE was accepted";
        } catch (const InvalidArgument& e) {
            EXPECT_NE(std::string(e.what()).find(bad + ":2"), std::string::npos) << e.what();
        }
    }
    {
        ScopedEnv env("GCRAY_TUNING_FILE", path + ".missing");
        EXPECT_THROW(ops::gemm_default_params(dev), InvalidArgument);
    }
    {
        ScopedEnv env("GCRAY_TUNING_FILE", "");
        EXPECT_EQ(ops::gemm_param_fields(ops::gemm_default_params(dev)),
                  ops::gemm_param_fields(ops::gemm_params_from(dev, {shipped_tuning()})));
    }
    fs::remove(path);
    fs::remove(bad);
}
