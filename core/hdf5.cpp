#include "core/hdf5.hpp"

#include <hdf5.h>

#include <mutex>

#include "core/error.hpp"

namespace arteria {
namespace {

namespace fs = std::filesystem;

// HDF5 prints its error stack to stderr by default; we report through IoError instead.
void silenceHdf5() {
  static std::once_flag once;
  std::call_once(once, [] { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); });
}

// The innermost message on HDF5's error stack, which usually names the actual cause.
std::string hdf5Reason() {
  std::string reason;
  H5Ewalk2(
      H5E_DEFAULT, H5E_WALK_UPWARD,
      [](unsigned n, const H5E_error2_t* err, void* data) -> herr_t {
        if (n == 0 && err->desc) *static_cast<std::string*>(data) = err->desc;
        return 0;
      },
      &reason);
  H5Eclear2(H5E_DEFAULT);
  return reason;
}

// Owns one HDF5 identifier.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(Handle&& other) noexcept : id_(other.id_), close_(other.close_) { other.id_ = -1; }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

[[noreturn]] void fail(const fs::path& file, const std::string& what) {
  const std::string reason = hdf5Reason();
  throw IoError(file, reason.empty() ? what : what + " (" + reason + ")");
}

hid_t fileId(long long id) { return static_cast<hid_t>(id); }

// Whether every link along `name` exists (H5Lexists fails on a missing intermediate).
bool pathExists(hid_t file, const std::string& name) {
  std::size_t pos = 0;
  while (true) {
    pos = name.find('/', pos + 1);
    const std::string prefix = name.substr(0, pos);
    if (!prefix.empty() && prefix != "/" && H5Lexists(file, prefix.c_str(), H5P_DEFAULT) <= 0) return false;
    if (pos == std::string::npos) return true;
  }
}

template <class T>
void writeDataset(const fs::path& path, long long id, const std::string& name,
                  const std::vector<std::size_t>& shape, const T* data, hid_t type) {
  const hid_t file = fileId(id);
  if (pathExists(file, name) && H5Ldelete(file, name.c_str(), H5P_DEFAULT) < 0)
    fail(path, "cannot replace dataset '" + name + "'");
  std::vector<hsize_t> dims(shape.begin(), shape.end());
  Handle space(dims.empty() ? H5Screate(H5S_SCALAR)
                            : H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr),
               H5Sclose);
  if (!space.valid()) fail(path, "cannot create dataspace for '" + name + "'");
  // No modification times in the object headers: same data, same file bytes. So the groups
  // along the path are created here rather than by HDF5's intermediate-group option.
  Handle gcpl(H5Pcreate(H5P_GROUP_CREATE), H5Pclose);
  H5Pset_obj_track_times(gcpl.get(), false);
  for (std::size_t slash = name.find('/', 1); slash != std::string::npos; slash = name.find('/', slash + 1)) {
    const std::string group = name.substr(0, slash);
    if (H5Lexists(file, group.c_str(), H5P_DEFAULT) > 0) continue;
    Handle g(H5Gcreate2(file, group.c_str(), H5P_DEFAULT, gcpl.get(), H5P_DEFAULT), H5Gclose);
    if (!g.valid()) fail(path, "cannot create group '" + group + "'");
  }
  Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  H5Pset_obj_track_times(dcpl.get(), false);
  Handle set(H5Dcreate2(file, name.c_str(), type, space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT),
             H5Dclose);
  if (!set.valid()) fail(path, "cannot create dataset '" + name + "'");
  std::size_t count = 1;
  for (auto d : shape) count *= d;
  if (count > 0 && H5Dwrite(set.get(), type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
    fail(path, "cannot write dataset '" + name + "'");
  // Flushing here surfaces write errors (disk full) in write(), not in the destructor.
  if (H5Fflush(file, H5F_SCOPE_LOCAL) < 0) fail(path, "cannot flush after writing '" + name + "'");
}

template <class T>
H5Array<T> readDataset(const fs::path& path, long long id, const std::string& name, hid_t mem_type) {
  const hid_t file = fileId(id);
  if (!pathExists(file, name)) throw IoError(path, "no dataset '" + name + "'");
  Handle set(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (!set.valid()) fail(path, "'" + name + "' is not a dataset");
  Handle type(H5Dget_type(set.get()), H5Tclose);
  const H5T_class_t cls = H5Tget_class(type.get());
  if (cls != H5T_INTEGER && cls != H5T_FLOAT)
    throw IoError(path, "dataset '" + name + "' is not numeric");
  Handle space(H5Dget_space(set.get()), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank < 0) fail(path, "cannot read the shape of '" + name + "'");
  std::vector<hsize_t> dims(rank);
  H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  H5Array<T> out;
  std::size_t count = 1;
  for (auto d : dims) {
    out.shape.push_back(static_cast<std::size_t>(d));
    count *= static_cast<std::size_t>(d);
  }
  out.values.resize(count);
  if (count > 0 && H5Dread(set.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.values.data()) < 0)
    fail(path, "cannot read dataset '" + name + "'");
  return out;
}

Handle openObject(const fs::path& path, long long id, const std::string& object) {
  if (!pathExists(fileId(id), object)) throw IoError(path, "no object '" + object + "'");
  Handle obj(H5Oopen(fileId(id), object.c_str(), H5P_DEFAULT), H5Oclose);
  if (!obj.valid()) fail(path, "cannot open '" + object + "'");
  return obj;
}

// Replaces attribute `key` of `object` with a new one of `type` and writes `data`.
void writeAttribute(const fs::path& path, long long id, const std::string& object,
                    const std::string& key, hid_t type, const void* data) {
  Handle obj = openObject(path, id, object);
  if (H5Aexists(obj.get(), key.c_str()) > 0) H5Adelete(obj.get(), key.c_str());
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate2(obj.get(), key.c_str(), type, space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  if (!attr.valid() || H5Awrite(attr.get(), type, data) < 0)
    fail(path, "cannot write attribute '" + key + "' of '" + object + "'");
}

Handle openAttribute(const fs::path& path, const std::string& object, const std::string& key,
                     const Handle& obj) {
  if (H5Aexists(obj.get(), key.c_str()) <= 0)
    throw IoError(path, "no attribute '" + key + "' on '" + object + "'");
  Handle attr(H5Aopen(obj.get(), key.c_str(), H5P_DEFAULT), H5Aclose);
  if (!attr.valid()) fail(path, "cannot open attribute '" + key + "'");
  return attr;
}

}  // namespace

H5File::H5File(const fs::path& path, Mode mode) : path_(path) {
  silenceHdf5();
  const std::string name = path.string();
  if (mode == Mode::Create) {
    // The root group without modification times either (see writeDataset).
    const hid_t fcpl = H5Pcreate(H5P_FILE_CREATE);
    H5Pset_obj_track_times(fcpl, false);
    id_ = H5Fcreate(name.c_str(), H5F_ACC_TRUNC, fcpl, H5P_DEFAULT);
    H5Pclose(fcpl);
    if (id_ < 0) fail(path, "cannot create HDF5 file");
    return;
  }
  std::error_code ec;
  if (!fs::exists(path, ec)) throw IoError(path, "no such file");
  if (fs::is_directory(path, ec)) throw IoError(path, "is a directory, not a file");
  if (fs::file_size(path, ec) == 0) throw IoError(path, "file is empty");
  if (H5Fis_hdf5(name.c_str()) <= 0) {
    hdf5Reason();
    throw IoError(path, "not an HDF5 file (bad signature or truncated)");
  }
  id_ = H5Fopen(name.c_str(), mode == Mode::Read ? H5F_ACC_RDONLY : H5F_ACC_RDWR, H5P_DEFAULT);
  if (id_ < 0) fail(path, "cannot open HDF5 file");
}

H5File::~H5File() {
  if (id_ >= 0) H5Fclose(fileId(id_));
}

H5File::H5File(H5File&& other) noexcept : path_(std::move(other.path_)), id_(other.id_) { other.id_ = -1; }

void H5File::write(const std::string& name, const std::vector<std::size_t>& shape, const double* data) {
  writeDataset(path_, id_, name, shape, data, H5T_NATIVE_DOUBLE);
}
void H5File::write(const std::string& name, const std::vector<std::size_t>& shape, const float* data) {
  writeDataset(path_, id_, name, shape, data, H5T_NATIVE_FLOAT);
}
void H5File::write(const std::string& name, const std::vector<std::size_t>& shape, const std::int32_t* data) {
  writeDataset(path_, id_, name, shape, data, H5T_NATIVE_INT32);
}
void H5File::write(const std::string& name, const std::vector<std::size_t>& shape, const std::int64_t* data) {
  writeDataset(path_, id_, name, shape, data, H5T_NATIVE_INT64);
}

bool H5File::has(const std::string& name) const {
  silenceHdf5();
  const bool exists = pathExists(fileId(id_), name);
  H5Eclear2(H5E_DEFAULT);
  return exists;
}

H5Array<double> H5File::readDouble(const std::string& name) const {
  return readDataset<double>(path_, id_, name, H5T_NATIVE_DOUBLE);
}

H5Array<std::int64_t> H5File::readInt(const std::string& name) const {
  return readDataset<std::int64_t>(path_, id_, name, H5T_NATIVE_INT64);
}

void H5File::setAttribute(const std::string& key, double value, const std::string& object) {
  writeAttribute(path_, id_, object, key, H5T_NATIVE_DOUBLE, &value);
}

void H5File::setAttribute(const std::string& key, const std::string& value, const std::string& object) {
  // Variable-length UTF-8: what h5py writes for a Python str, and reads back as str.
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), H5T_VARIABLE);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  const char* text = value.c_str();
  writeAttribute(path_, id_, object, key, type.get(), &text);
}

double H5File::attributeDouble(const std::string& key, const std::string& object) const {
  Handle obj = openObject(path_, id_, object);
  Handle attr = openAttribute(path_, object, key, obj);
  Handle type(H5Aget_type(attr.get()), H5Tclose);
  const H5T_class_t cls = H5Tget_class(type.get());
  Handle space(H5Aget_space(attr.get()), H5Sclose);
  if ((cls != H5T_INTEGER && cls != H5T_FLOAT) || H5Sget_simple_extent_npoints(space.get()) != 1)
    throw IoError(path_, "attribute '" + key + "' is not a number");
  double value = 0;
  if (H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &value) < 0) fail(path_, "cannot read attribute '" + key + "'");
  return value;
}

std::string H5File::attributeString(const std::string& key, const std::string& object) const {
  Handle obj = openObject(path_, id_, object);
  Handle attr = openAttribute(path_, object, key, obj);
  Handle type(H5Aget_type(attr.get()), H5Tclose);
  Handle space(H5Aget_space(attr.get()), H5Sclose);
  if (H5Tget_class(type.get()) != H5T_STRING || H5Sget_simple_extent_npoints(space.get()) != 1)
    throw IoError(path_, "attribute '" + key + "' is not a string");
  if (H5Tis_variable_str(type.get()) > 0) {
    Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mem.get(), H5T_VARIABLE);
    H5Tset_cset(mem.get(), H5Tget_cset(type.get()));
    char* text = nullptr;
    if (H5Aread(attr.get(), mem.get(), &text) < 0) fail(path_, "cannot read attribute '" + key + "'");
    std::string value = text ? text : "";
    H5free_memory(text);
    return value;
  }
  const std::size_t size = H5Tget_size(type.get());
  std::string value(size, '\0');
  if (H5Aread(attr.get(), type.get(), value.data()) < 0) fail(path_, "cannot read attribute '" + key + "'");
  value.resize(value.find('\0') == std::string::npos ? size : value.find('\0'));
  while (!value.empty() && value.back() == ' ') value.pop_back();  // space-padded strings
  return value;
}

}  // namespace arteria
