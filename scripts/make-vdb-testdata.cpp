// Writes the OpenVDB test files of cloudfit-volume (testdata/vdb) with OpenVDB itself, prints
// their expected statistics, and writes raw Blosc frames for the Blosc decoder's unit tests.
//
// Built and run by scripts/make-vdb-testdata.sh; see testdata/vdb/README.md for what each file
// exercises. Usage:
//   make-vdb-testdata write DIR        the C++-written .vdb files
//   make-vdb-testdata stats FILE...    one Markdown table row per grid, read back through OpenVDB
//   make-vdb-testdata blosc DIR        Blosc frames of a known byte pattern (see bloscPattern)
//
// All densities follow ballValue(), which is exact in half precision, so the Rust tests can
// recompute every voxel value.

#include <openvdb/openvdb.h>
#include <openvdb/io/Stream.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <blosc.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

using namespace openvdb;

namespace {

// A tree with node log2 dimensions 2, 2, 2: root tiles span only 64 voxels, so a root tile can be
// densified in a test, and uncompressed internal nodes stay small.
using SmallFloatTree = tree::Tree4<float, 2, 2, 2>::Type;
using SmallFloatGrid = Grid<SmallFloatTree>;
using SmallDoubleTree = tree::Tree4<double, 2, 2, 2>::Type;
using SmallDoubleGrid = Grid<SmallDoubleTree>;

// The density of voxel (x, y, z): k / 32 for k in 1..=17 (exact in half precision).
float ballValue(int x, int y, int z)
{
    const int k = ((x * 7 + y * 13 + z * 3) % 17 + 17) % 17;
    return float(k + 1) / 32.0f;
}

// The ellipsoid every density file holds: 4 dx^2 + 9 dy^2 + 16 dz^2 <= 144 around `centre`
// (semi-axes 6, 4, 3). The default centre (-8, -6, -5) keeps it inside one root child (small
// files) while it straddles leaf boundaries at negative coordinates.
const Coord BLOB_CENTRE(-8, -6, -5);

template<typename GridT>
void addBlob(GridT& grid, const Coord& c = BLOB_CENTRE)
{
    using ValueT = typename GridT::ValueType;
    auto acc = grid.getAccessor();
    for (int x = c.x() - 6; x <= c.x() + 6; ++x) {
        for (int y = c.y() - 4; y <= c.y() + 4; ++y) {
            for (int z = c.z() - 3; z <= c.z() + 3; ++z) {
                const int dx = x - c.x(), dy = y - c.y(), dz = z - c.z();
                if (4 * dx * dx + 9 * dy * dy + 16 * dz * dz <= 144) {
                    acc.setValueOn(Coord(x, y, z), ValueT(ballValue(x, y, z)));
                }
            }
        }
    }
}

// A 4^3 cube of densities with its minimum corner at `corner` (a small extra grid).
template<typename GridT>
typename GridT::Ptr cubeGrid(const std::string& name, const Coord& corner)
{
    using ValueT = typename GridT::ValueType;
    auto grid = GridT::create(ValueT(0));
    grid->setName(name);
    auto acc = grid->getAccessor();
    for (int i = 0; i < 4; ++i) {
        for (int j = 0; j < 4; ++j) {
            for (int k = 0; k < 4; ++k) {
                const Coord xyz = corner.offsetBy(i, j, k);
                acc.setValueOn(xyz, ValueT(ballValue(xyz.x(), xyz.y(), xyz.z())));
            }
        }
    }
    return grid;
}

template<typename GridT>
typename GridT::Ptr blobGrid(const std::string& name, GridClass cls, double voxelSize)
{
    auto grid = GridT::create(typename GridT::ValueType(0));
    grid->setName(name);
    grid->setGridClass(cls);
    grid->setTransform(math::Transform::createLinearTransform(voxelSize));
    addBlob(*grid);
    return grid;
}

void writeFile(const std::string& path, const GridPtrVec& grids, uint32_t compression)
{
    io::File file(path);
    file.setCompression(compression);
    file.write(grids);
    file.close();
}

void writeOne(const std::string& path, GridBase::Ptr grid, uint32_t compression)
{
    writeFile(path, GridPtrVec{grid}, compression);
}

const uint32_t ZIP = io::COMPRESS_ZIP;
const uint32_t MASK = io::COMPRESS_ACTIVE_MASK;
const uint32_t BLOSC = io::COMPRESS_BLOSC;
const uint32_t NONE = io::COMPRESS_NONE;

math::Transform::Ptr transformOf(math::MapBase::Ptr map)
{
    return math::Transform::Ptr(new math::Transform(map));
}

// Seven leaves at x = 64, 72, ..., 112, each with a diagonal pattern of active voxels and inactive
// values chosen so that OpenVDB's mask compression picks metadata byte v (0..=6) for leaf v.
// The background is 0.25.
FloatGrid::Ptr maskVariantsGrid(bool half)
{
    const float bg = 0.25f;
    auto grid = FloatGrid::create(bg);
    grid->setName("density");
    grid->setGridClass(GRID_UNKNOWN); // keep zip for the zip variant
    grid->setSaveFloatAsHalf(half);
    auto acc = grid->getAccessor();
    for (int v = 0; v <= 6; ++v) {
        const int ox = 64 + 8 * v;
        for (int i = 0; i < 8; ++i) {
            for (int j = 0; j < 8; ++j) {
                for (int k = 0; k < 8; ++k) {
                    const Coord xyz(ox + i, j, k);
                    if ((i + j + k) % 5 == 0) {
                        acc.setValueOn(xyz, ballValue(xyz.x(), j, k));
                        continue;
                    }
                    float inactive = bg;
                    switch (v) {
                        case 0: inactive = bg; break;                                   // +bg only
                        case 1: inactive = -bg; break;                                  // -bg only
                        case 2: inactive = 0.125f; break;                               // one value
                        case 3: inactive = (i % 2 == 0) ? -bg : bg; break;              // -bg / +bg
                        case 4: inactive = (i % 2 == 0) ? 0.125f : bg; break;           // bg / one
                        case 5: inactive = (i % 2 == 0) ? 0.125f : 0.375f; break;       // two values
                        default: inactive = 0.125f * float(1 + 2 * (i % 3)); break;     // three
                    }
                    acc.setValueOff(xyz, inactive);
                }
            }
        }
    }
    addBlob(*grid);
    return grid;
}

int writeAll(const std::string& dir)
{
    const auto p = [&](const char* name) { return dir + "/" + name; };

    // Compression variants of the ball in the standard 5-4-3 tree. Zip files use the unknown grid
    // class: OpenVDB drops zip for fog volumes and level sets.
    writeOne(p("zip.vdb"), blobGrid<FloatGrid>("density", GRID_UNKNOWN, 1.0), ZIP);
    writeOne(p("mask.vdb"), blobGrid<FloatGrid>("density", GRID_FOG_VOLUME, 1.0), MASK);
    writeOne(p("zip_mask.vdb"), blobGrid<FloatGrid>("density", GRID_UNKNOWN, 1.0), ZIP | MASK);
    writeOne(p("blosc.vdb"), blobGrid<FloatGrid>("density", GRID_FOG_VOLUME, 1.0), BLOSC);
    writeOne(p("blosc_mask.vdb"), blobGrid<FloatGrid>("density", GRID_FOG_VOLUME, 0.5),
        BLOSC | MASK);
    writeOne(p("blosc_zip_mask.vdb"), blobGrid<FloatGrid>("density", GRID_UNKNOWN, 1.0),
        BLOSC | ZIP | MASK);
    writeOne(p("double_blosc_mask.vdb"), blobGrid<DoubleGrid>("density", GRID_FOG_VOLUME, 1.0),
        BLOSC | MASK);
    writeOne(p("double_zip.vdb"), blobGrid<DoubleGrid>("density", GRID_UNKNOWN, 1.0), ZIP);
    {
        auto g = blobGrid<FloatGrid>("density", GRID_UNKNOWN, 1.0);
        g->setSaveFloatAsHalf(true);
        writeOne(p("half_zip_mask.vdb"), g, ZIP | MASK);
    }
    {
        auto g = blobGrid<FloatGrid>("density", GRID_FOG_VOLUME, 1.0);
        g->setSaveFloatAsHalf(true);
        writeOne(p("half_blosc.vdb"), g, BLOSC);
    }
    {
        auto g = blobGrid<DoubleGrid>("density", GRID_FOG_VOLUME, 1.0);
        g->setSaveFloatAsHalf(true);
        writeOne(p("half_double_blosc_mask.vdb"), g, BLOSC | MASK);
    }

    // Uncompressed files use the small 2-2-2 tree: an uncompressed 5-4-3 internal node alone
    // takes 128 KiB.
    writeOne(p("none_222.vdb"), blobGrid<SmallFloatGrid>("density", GRID_FOG_VOLUME, 1.0), NONE);
    writeOne(p("none_double_222.vdb"),
        blobGrid<SmallDoubleGrid>("density", GRID_FOG_VOLUME, 1.0), NONE);
    {
        auto g = blobGrid<SmallFloatGrid>("density", GRID_FOG_VOLUME, 1.0);
        g->setSaveFloatAsHalf(true);
        writeOne(p("none_half_222.vdb"), g, NONE);
    }

    // Every mask-compression metadata byte, with and without zip, blosc and half floats.
    writeOne(p("mask_variants.vdb"), maskVariantsGrid(false), MASK);
    writeOne(p("mask_variants_zip.vdb"), maskVariantsGrid(false), ZIP | MASK);
    writeOne(p("mask_variants_blosc.vdb"), maskVariantsGrid(false), BLOSC | MASK);
    writeOne(p("mask_variants_half.vdb"), maskVariantsGrid(true), BLOSC | MASK);
    writeOne(p("mask_variants_half_zip.vdb"), maskVariantsGrid(true), ZIP | MASK);

    // Tiles in the standard tree: an active level-1 tile (8^3 at (16, 0, 0)), an active level-2
    // tile (128^3 at (128, 0, 0)), an inactive level-2 tile and an inactive root tile with
    // non-background values (both must be ignored).
    {
        auto g = blobGrid<FloatGrid>("density", GRID_FOG_VOLUME, 1.0);
        g->tree().addTile(1, Coord(16, 0, 0), 0.5f, true);
        g->tree().addTile(2, Coord(128, 0, 0), 0.75f, true);
        g->tree().addTile(2, Coord(256, 0, 0), 3.0f, false);
        g->tree().addTile(3, Coord(-8192, 0, 0), 2.0f, false);
        writeOne(p("tiles.vdb"), g, BLOSC | MASK);
        auto z = g->deepCopy();
        z->setGridClass(GRID_UNKNOWN);
        writeOne(p("tiles_zip.vdb"), z, ZIP);
    }
    // An active root tile of the standard tree covers 4096^3 voxels: too many to densify.
    {
        auto g = blobGrid<FloatGrid>("density", GRID_FOG_VOLUME, 1.0);
        g->tree().addTile(3, Coord(4096, 0, 0), 0.5f, true);
        writeOne(p("root_tile.vdb"), g, BLOSC | MASK);
    }
    // Tiles at every level of the 2-2-2 tree: root (64^3 at (64, 0, 0)), level 2 (16^3 at
    // (16, 16, 16)), level 1 (4^3 at (8, 8, 8)), and an inactive root tile.
    {
        auto g = blobGrid<SmallFloatGrid>("density", GRID_FOG_VOLUME, 1.0);
        g->tree().addTile(3, Coord(64, 0, 0), 0.25f, true);
        g->tree().addTile(2, Coord(16, 16, 16), 0.5f, true);
        g->tree().addTile(1, Coord(8, 8, 8), 0.625f, true);
        g->tree().addTile(3, Coord(-128, 0, 0), 1.0f, false);
        writeOne(p("tiles_222.vdb"), g, BLOSC | MASK);
        auto n = g->deepCopy();
        writeOne(p("tiles_none_222.vdb"), n, NONE);
        // Half floats: internal-node tile values are stored as halves, root tiles in full.
        auto h = g->deepCopy();
        h->setGridClass(GRID_UNKNOWN);
        h->setSaveFloatAsHalf(true);
        writeOne(p("tiles_half_zip_222.vdb"), h, ZIP);
    }

    // The blob centred at (1, -1, 4), straddling four root children.
    {
        auto g = FloatGrid::create(0.0f);
        g->setName("density");
        g->setGridClass(GRID_FOG_VOLUME);
        addBlob(*g, Coord(1, -1, 4));
        writeOne(p("straddle.vdb"), g, BLOSC | MASK);
    }

    // Several grids in one file.
    {
        auto temperature = cubeGrid<FloatGrid>("temperature", Coord(-12, -4, -4));
        temperature->tree().addTile(1, Coord(-32, -8, -8), 0.5f, true);
        auto density = blobGrid<FloatGrid>("density", GRID_FOG_VOLUME, 1.0);
        auto velocity = Vec3SGrid::create(Vec3s(0.0f));
        velocity->setName("velocity");
        velocity->tree().setValueOn(Coord(-1, -2, -3), Vec3s(1.0f, 2.0f, 3.0f));
        velocity->tree().setValueOn(Coord(-9, -20, -3), Vec3s(4.0f, 5.0f, 6.0f));
        auto heat = cubeGrid<DoubleGrid>("heat", Coord(-4, -4, -4));
        heat->setTransform(math::Transform::createLinearTransform(2.0));
        writeFile(p("multi.vdb"), GridPtrVec{temperature, velocity, density, heat}, BLOSC | MASK);

        auto smoke = blobGrid<FloatGrid>("smoke", GRID_FOG_VOLUME, 1.0);
        writeFile(p("one_scalar.vdb"), GridPtrVec{velocity, smoke}, BLOSC | MASK);
        auto fuel = cubeGrid<FloatGrid>("fuel", Coord(-4, -4, -4));
        writeFile(p("two_scalars.vdb"), GridPtrVec{smoke, velocity, fuel}, BLOSC | MASK);
        writeFile(p("vector_only.vdb"), GridPtrVec{velocity}, BLOSC | MASK);

        // Written as a stream: no grid offsets, so a reader must parse the vector grid to reach
        // the density grid.
        auto halfDensity = density->deepCopy();
        halfDensity->setSaveFloatAsHalf(true);
        std::ofstream os(p("stream.vdb"), std::ios_base::binary);
        io::Stream(os).write(GridCPtrVec{velocity, halfDensity});
    }
    // A grid instanced from another (shares its tree).
    {
        auto density = blobGrid<FloatGrid>("density", GRID_FOG_VOLUME, 1.0);
        auto copy = density->copyGrid(); // shallow: same tree
        copy->setName("density_instance");
        writeFile(p("instance.vdb"), GridPtrVec{density, copy}, BLOSC | MASK);
    }

    // Transforms.
    {
        auto g = blobGrid<FloatGrid>("density", GRID_FOG_VOLUME, 1.0);
        g->setTransform(transformOf(math::MapBase::Ptr(new math::ScaleTranslateMap(
            Vec3d(0.5, 0.25, 2.0), Vec3d(10.0, -5.0, 3.0)))));
        writeOne(p("scale_translate.vdb"), g, BLOSC | MASK);
        g->setTransform(transformOf(math::MapBase::Ptr(new math::ScaleMap(
            Vec3d(0.5, 0.25, 2.0)))));
        writeOne(p("scale.vdb"), g, BLOSC | MASK);
        g->setTransform(transformOf(math::MapBase::Ptr(new math::UniformScaleTranslateMap(
            0.1, Vec3d(1.0, 2.0, 3.0)))));
        writeOne(p("uniform_scale_translate.vdb"), g, BLOSC | MASK);
        g->setTransform(transformOf(math::MapBase::Ptr(new math::TranslationMap(
            Vec3d(10.0, -5.0, 3.0)))));
        writeOne(p("translation.vdb"), g, BLOSC | MASK);
        auto rotated = math::Transform::createLinearTransform(1.0);
        rotated->preRotate(0.5, math::Y_AXIS);
        g->setTransform(rotated);
        writeOne(p("rotated.vdb"), g, BLOSC | MASK);
    }

    // Grids a density reader must refuse: a level set (negative values, nonzero background) and
    // an empty grid.
    {
        auto ls = tools::createLevelSetSphere<FloatGrid>(3.0f, Vec3f(-8.0f), 1.0f, 2.0f);
        ls->setName("density");
        writeOne(p("level_set.vdb"), ls, BLOSC | MASK);
        auto empty = FloatGrid::create(0.0f);
        empty->setName("density");
        empty->setGridClass(GRID_FOG_VOLUME);
        writeOne(p("empty.vdb"), empty, BLOSC | MASK);
    }
    return 0;
}

std::string boxString(const CoordBBox& box, bool empty)
{
    if (empty) return "(empty)";
    std::ostringstream os;
    os << "[" << box.min().x() << ", " << box.min().y() << ", " << box.min().z() << "] .. ["
       << box.max().x() << ", " << box.max().y() << ", " << box.max().z() << "]";
    return os.str();
}

const char* className(GridClass c)
{
    switch (c) {
        case GRID_LEVEL_SET: return "level set";
        case GRID_FOG_VOLUME: return "fog volume";
        case GRID_STAGGERED: return "staggered";
        default: return "unknown";
    }
}

template<typename GridT>
bool printScalarStats(const std::string& file, const GridBase::Ptr& base)
{
    auto grid = GridBase::grid<GridT>(base);
    if (!grid) return false;
    double sum = 0.0;
    for (auto it = grid->tree().cbeginValueOn(); it; ++it) {
        sum += double(*it) * double(it.getVoxelCount());
    }
    const CoordBBox box = grid->evalActiveVoxelBoundingBox();
    std::printf("| %s | %s | %s | %s | %s | %llu | %s | %.9g |\n", file.c_str(),
        grid->getName().c_str(), grid->type().c_str(), className(grid->getGridClass()),
        grid->saveFloatAsHalf() ? "yes" : "no",
        static_cast<unsigned long long>(grid->activeVoxelCount()),
        boxString(box, grid->empty()).c_str(),
        sum);
    return true;
}

int printStats(int argc, char** argv)
{
    for (int i = 0; i < argc; ++i) {
        const std::string path = argv[i];
        const std::string file = path.substr(path.find_last_of('/') + 1);
        io::File f(path);
        f.open();
        GridPtrVecPtr grids = f.getGrids();
        for (const auto& g : *grids) {
            if (printScalarStats<FloatGrid>(file, g)) continue;
            if (printScalarStats<DoubleGrid>(file, g)) continue;
            if (printScalarStats<SmallFloatGrid>(file, g)) continue;
            if (printScalarStats<SmallDoubleGrid>(file, g)) continue;
            const CoordBBox box = g->evalActiveVoxelBoundingBox();
            std::printf("| %s | %s | %s | %s | %s | %llu | %s | - |\n", file.c_str(),
                g->getName().c_str(), g->type().c_str(), className(g->getGridClass()),
                g->saveFloatAsHalf() ? "yes" : "no",
                static_cast<unsigned long long>(g->activeVoxelCount()),
                boxString(box, g->empty()).c_str());
        }
        f.close();
    }
    return 0;
}

// The bytes every Blosc frame encodes: little-endian f32 values ((i * 37) % 23) * 0.5, with every
// third run of 64 values zeroed, truncated to `n` bytes.
std::vector<uint8_t> bloscPattern(size_t n)
{
    std::vector<uint8_t> bytes((n + 3) / 4 * 4);
    for (size_t i = 0; i < bytes.size() / 4; ++i) {
        float v = ((i / 64) % 3 == 0) ? 0.0f : float((i * 37) % 23) * 0.5f;
        std::memcpy(&bytes[4 * i], &v, 4);
    }
    bytes.resize(n);
    return bytes;
}

int writeBlosc(const std::string& dir)
{
    struct Case { const char* name; const char* codec; int clevel; int shuffle; size_t typesize;
        size_t nbytes; int blocksize; };
    const Case cases[] = {
        {"blosclz_shuffle_ts4", "blosclz", 5, BLOSC_SHUFFLE, 4, 4096, 0},
        {"blosclz_noshuffle_leftover", "blosclz", 9, BLOSC_NOSHUFFLE, 4, 4002, 1024},
        {"blosclz_shuffle_ts8_leftover", "blosclz", 9, BLOSC_SHUFFLE, 8, 5000, 1024},
        {"blosclz_bitshuffle_ts4", "blosclz", 9, BLOSC_BITSHUFFLE, 4, 4096, 1024},
        {"blosclz_bitshuffle_ts8_odd", "blosclz", 9, BLOSC_BITSHUFFLE, 8, 4000, 1000},
        {"lz4_shuffle_ts4", "lz4", 9, BLOSC_SHUFFLE, 4, 2048, 2048},
        {"lz4_shuffle_ts4_half", "lz4", 9, BLOSC_SHUFFLE, 4, 1026, 1026},
        {"lz4hc_shuffle_ts2", "lz4hc", 9, BLOSC_SHUFFLE, 2, 3000, 0},
        {"lz4_bitshuffle_ts4_blocks", "lz4", 9, BLOSC_BITSHUFFLE, 4, 8192, 2048},
        {"zlib_shuffle_ts4", "zlib", 9, BLOSC_SHUFFLE, 4, 4096, 1024},
        {"memcpy_clevel0", "lz4", 0, BLOSC_SHUFFLE, 4, 2048, 0},
        {"memcpy_small", "lz4", 9, BLOSC_SHUFFLE, 4, 100, 0},
        {"zstd_shuffle_ts4", "zstd", 9, BLOSC_SHUFFLE, 4, 4096, 0},
        {"empty", "lz4", 9, BLOSC_SHUFFLE, 4, 0, 0},
    };
    for (const Case& c : cases) {
        const std::vector<uint8_t> src = bloscPattern(c.nbytes);
        std::vector<uint8_t> dst(c.nbytes + BLOSC_MAX_OVERHEAD);
        const int n = blosc_compress_ctx(c.clevel, c.shuffle, c.typesize, c.nbytes, src.data(),
            dst.data(), dst.size(), c.codec, c.blocksize, 1);
        if (n <= 0) {
            std::fprintf(stderr, "blosc case %s failed (%d)\n", c.name, n);
            return 1;
        }
        std::vector<uint8_t> back(c.nbytes + 1);
        if (blosc_decompress_ctx(dst.data(), back.data(), back.size(), 1) != int(c.nbytes)) {
            std::fprintf(stderr, "blosc case %s does not round-trip\n", c.name);
            return 1;
        }
        std::ofstream os(dir + "/" + c.name + ".blosc", std::ios_base::binary);
        os.write(reinterpret_cast<const char*>(dst.data()), n);
        std::printf("| %s.blosc | %s | %d | %d | %zu | %zu | %d | %d | 0x%02x |\n", c.name,
            c.codec, c.clevel, c.shuffle, c.typesize, c.nbytes, c.blocksize, n, dst[2]);
    }
    return 0;
}

} // namespace

int main(int argc, char** argv)
{
    openvdb::initialize();
    SmallFloatGrid::registerGrid();
    SmallDoubleGrid::registerGrid();
    if (argc >= 3 && std::string(argv[1]) == "write") return writeAll(argv[2]);
    if (argc >= 2 && std::string(argv[1]) == "stats") return printStats(argc - 2, argv + 2);
    if (argc >= 3 && std::string(argv[1]) == "blosc") return writeBlosc(argv[2]);
    std::fprintf(stderr, "usage: %s write DIR | stats FILE... | blosc DIR\n", argv[0]);
    return 2;
}
