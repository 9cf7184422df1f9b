#include "dishmotion/service/record.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <memory>

#include "dishmotion/core/error.hpp"

namespace dishmotion::service {
namespace {
// A prepared statement kept by the store (prepared once, SQLITE_PREPARE_PERSISTENT), reset and unbound when
// the caller is done with it.
struct Reset {
  void operator()(sqlite3_stmt* s) const {
    sqlite3_reset(s);
    sqlite3_clear_bindings(s);
  }
};
using Stmt = std::unique_ptr<sqlite3_stmt, Reset>;

void bind_text(sqlite3_stmt* s, int i, const std::string& v) {
  sqlite3_bind_text(s, i, v.c_str(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
}
std::string text(sqlite3_stmt* s, int i) {
  const unsigned char* t = sqlite3_column_text(s, i);
  return t ? reinterpret_cast<const char*>(t) : "";
}
}  // namespace

nlohmann::json event_json(std::uint64_t id, const Event& e, const std::string& axis_name) {
  nlohmann::json j = {{"id", id}, {"time", e.time}, {"kind", to_string(e.kind)}, {"text", e.text}};
  if (e.command) j["command"] = e.command;
  if (e.completion != Completion::kNone) j["completion"] = to_string(e.completion);
  if (!axis_name.empty()) j["axis"] = axis_name;
  if (e.refusal != Refusal::kNone) j["code"] = to_string(e.refusal);
  if (e.kind == Event::Kind::kFault || e.kind == Event::Kind::kWarning) {
    j["value"] = e.value;
    j["limit"] = e.limit;
  }
  return j;
}

SqliteStore::SqliteStore(const std::string& path) : path_(path) {
  // SQLite's allocation statistics off: with them every allocation of every connection takes one global
  // mutex, and the record's readers and the command path's commits would contend on it (a reader preempted
  // while holding it delays a command). Process-wide, before SQLite's first use (afterwards a no-op).
  static const bool memstatus_off = [] {
    sqlite3_config(SQLITE_CONFIG_MEMSTATUS, 0);
    return true;
  }();
  (void)memstatus_off;
  // Readable by its owner alone (it holds who commanded what): the file made 0600 before SQLite opens it,
  // whose log and shared-memory files then take the same mode.
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (fd < 0 || ::fchmod(fd, 0600) != 0) {
    const std::string why = std::strerror(errno);
    if (fd >= 0) ::close(fd);
    throw StoreError(fmt::format("{}: cannot open the record: {}", path, why));
  }
  ::close(fd);
  if (sqlite3_open(path.c_str(), &db_) != SQLITE_OK) {
    const std::string why = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    db_ = nullptr;
    throw StoreError(fmt::format("{}: cannot open the record: {}", path, why));
  }
  try {
    sqlite3_busy_timeout(db_, 2000);
    exec("PRAGMA journal_mode=WAL");
    exec("PRAGMA synchronous=FULL");
    // No checkpoint inside a commit (it would copy the WAL into the file and fsync it within a command's
    // answer): checkpoint() runs them on a connection of its own, beside the writer.
    exec("PRAGMA wal_autocheckpoint=0");
    exec("PRAGMA journal_size_limit=33554432");  // the log truncated back to 32 MiB when it restarts
    // A bounded page cache (1 MiB; SQLite's default is 2 MiB a connection): the resident memory reaches its
    // plateau within minutes. The writes append; the reads (events, telemetry) are by an index.
    exec("PRAGMA cache_size=-1024");
    exec(
        "CREATE TABLE IF NOT EXISTS commands (id INTEGER PRIMARY KEY, time REAL NOT NULL, "
        "command TEXT NOT NULL, args TEXT NOT NULL, front TEXT NOT NULL, who TEXT NOT NULL, answer TEXT, "
        "reason TEXT, completion TEXT, completion_reason TEXT, code TEXT)");
    exec(
        "CREATE TABLE IF NOT EXISTS events (id INTEGER PRIMARY KEY, time REAL NOT NULL, "
        "kind TEXT NOT NULL, command INTEGER, completion TEXT, axis TEXT, value REAL, limit_value REAL, "
        "text TEXT NOT NULL, code TEXT)");
    exec(
        "CREATE TABLE IF NOT EXISTS telemetry (time REAL NOT NULL, axis TEXT NOT NULL, demand REAL, actual "
        "REAL, error REAL, speed REAL, current REAL, torque REAL, temperature REAL, user_offset REAL, "
        "system_offset REAL, limit_switches INTEGER, drive_status TEXT, summary_state TEXT, motion_state TEXT, "
        "elevation REAL)");
    // A record written before refusal codes: the column added (empty for its old rows).
    for (const char* table : {"commands", "events"}) {
      bool has = false;
      const std::string info = fmt::format("PRAGMA table_info({})", table);
      Stmt c(prepare(info.c_str()));
      while (sqlite3_step(c.get()) == SQLITE_ROW) has = has || text(c.get(), 1) == "code";
      c.reset();
      if (!has) exec(fmt::format("ALTER TABLE {} ADD COLUMN code TEXT", table).c_str());
    }
    exec("CREATE INDEX IF NOT EXISTS telemetry_time ON telemetry(time)");
    exec("CREATE INDEX IF NOT EXISTS events_time ON events(time)");
    // Checked before it is used, never half-used: its pages whole (quick_check reads every page once:
    // seconds for a record of a gigabyte), and writable here (a change of the header in a transaction of
    // its own, which a full or read-only disk refuses).
    {
      Stmt c(prepare("PRAGMA quick_check"));
      std::string verdict;
      while (sqlite3_step(c.get()) == SQLITE_ROW)
        if (verdict.size() < 300) verdict += (verdict.empty() ? "" : "; ") + text(c.get(), 0);
      c.reset();
      if (verdict != "ok") throw StoreError(fmt::format("{}: the record is damaged: {}", path_, verdict));
    }
    try {
      exec("BEGIN IMMEDIATE");
      exec("PRAGMA user_version=1");
      exec("COMMIT");
    } catch (const StoreError& e) {
      sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
      throw StoreError(fmt::format("{}: the record cannot be written: {}", path_, e.what()));
    }
  } catch (...) {
    // The destructor does not run for a constructor that throws: close here.
    for (auto& [sql, st] : cache_) sqlite3_finalize(st);
    cache_.clear();
    sqlite3_close(db_);
    db_ = nullptr;
    throw;
  }
}

SqliteStore::~SqliteStore() {
  for (auto& [sql, st] : cache_) sqlite3_finalize(st);
  if (wal_fd_ >= 0) ::close(wal_fd_);
  sqlite3_close(checkpointer_);
  sqlite3_close(db_);
}

void SqliteStore::begin(bool durable) {
  // synchronous is the connection's: NORMAL for this transaction only (WAL mode: the commit writes the log
  // without an fsync; consistent after a crash, durable at the next sync() or FULL commit).
  if (!durable) exec("PRAGMA synchronous=NORMAL");
  durable_ = durable;
  try {
    exec("BEGIN IMMEDIATE");
  } catch (...) {
    if (!durable) exec("PRAGMA synchronous=FULL");
    durable_ = true;
    throw;
  }
}

void SqliteStore::commit() {
  exec("COMMIT");
  if (!durable_) {
    exec("PRAGMA synchronous=FULL");
    durable_ = true;
    batch_mark_.store(durable_commits_.load());
  } else {
    durable_commits_.fetch_add(1);  // its fsync covered the whole log, earlier batches included
  }
}

void SqliteStore::sync() {
  // A durable commit since the last batch's: that batch is on the disk already (the log is one file, and
  // the commit's fsync covered all of it).
  if (durable_commits_.load() > batch_mark_.load()) return;
  if (wal_fd_ < 0) wal_fd_ = ::open((path_ + "-wal").c_str(), O_RDONLY | O_CLOEXEC);
  if (wal_fd_ < 0) return;  // no log yet: nothing was written through it
  if (::fdatasync(wal_fd_) != 0)
    throw StoreError(
        fmt::format("{}-wal: fdatasync failed: the last telemetry batch may not be durable", path_));
}

void SqliteStore::checkpoint() {
  // PASSIVE: copies what no reader needs, without blocking the writer (WAL mode lets a checkpoint run beside
  // a transaction); the WAL restarts from its start once it has been copied whole.
  if (!checkpointer_) {
    // A new connection learns that the file is in WAL mode only when it first reads it: until then a
    // checkpoint does nothing (and the log would grow without bound).
    if (sqlite3_open(path_.c_str(), &checkpointer_) != SQLITE_OK ||
        sqlite3_exec(checkpointer_, "SELECT count(*) FROM sqlite_master", nullptr, nullptr, nullptr) !=
            SQLITE_OK) {
      const std::string why = checkpointer_ ? sqlite3_errmsg(checkpointer_) : "out of memory";
      sqlite3_close(checkpointer_);
      checkpointer_ = nullptr;
      throw StoreError(fmt::format("{}: cannot open the record for its checkpoints: {}", path_, why));
    }
    sqlite3_busy_timeout(checkpointer_, 100);
    sqlite3_exec(checkpointer_, "PRAGMA cache_size=-256", nullptr, nullptr, nullptr);  // it reads no tables
  }
  int log = 0, copied = 0;
  int rc = sqlite3_wal_checkpoint_v2(checkpointer_, nullptr, SQLITE_CHECKPOINT_PASSIVE, &log, &copied);
  if (rc != SQLITE_OK && rc != SQLITE_BUSY)
    throw StoreError(fmt::format("{}: checkpoint: {}", path_, sqlite3_errmsg(checkpointer_)));
  // Under a sustained command storm, or while a reader holds an old snapshot, a passive checkpoint never
  // copies the whole log, and the log would only grow (a fuzz run grew it to 4.8 GB): above the bound, a
  // TRUNCATE checkpoint waits for the writer and the readers (the busy timeout, 100 ms; else the next time)
  // and empties the log file.
  if (log > kMaxLogFrames) {
    rc = sqlite3_wal_checkpoint_v2(checkpointer_, nullptr, SQLITE_CHECKPOINT_TRUNCATE, &log, &copied);
    if (rc != SQLITE_OK && rc != SQLITE_BUSY)
      throw StoreError(fmt::format("{}: checkpoint: {}", path_, sqlite3_errmsg(checkpointer_)));
  }
}

void SqliteStore::rollback() {
  if (sqlite3_get_autocommit(db_) == 0) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  if (!durable_) {
    sqlite3_exec(db_, "PRAGMA synchronous=FULL", nullptr, nullptr, nullptr);
    durable_ = true;
  }
}

void SqliteStore::exec(const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string why = err ? err : "?";
    sqlite3_free(err);
    throw StoreError(fmt::format("{}: {}: {}", path_, sql, why));
  }
}

sqlite3_stmt* SqliteStore::prepare(const char* sql) {
  const auto it = cache_.find(sql);
  if (it != cache_.end()) return it->second;
  sqlite3_stmt* s = nullptr;
  if (sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &s, nullptr) != SQLITE_OK)
    throw StoreError(fmt::format("{}: {}: {}", path_, sql, sqlite3_errmsg(db_)));
  cache_.emplace(sql, s);
  return s;
}

std::uint64_t SqliteStore::add_command(double time, const std::string& command, const std::string& args,
                                       const std::string& front, const std::string& who) {
  Stmt s(prepare("INSERT INTO commands (time, command, args, front, who) VALUES (?, ?, ?, ?, ?)"));
  sqlite3_bind_double(s.get(), 1, time);
  bind_text(s.get(), 2, command);
  bind_text(s.get(), 3, args);
  bind_text(s.get(), 4, front);
  bind_text(s.get(), 5, who);
  if (sqlite3_step(s.get()) != SQLITE_DONE)
    throw StoreError(fmt::format("{}: cannot record the command: {}", path_, sqlite3_errmsg(db_)));
  return static_cast<std::uint64_t>(sqlite3_last_insert_rowid(db_));
}

void SqliteStore::answer_command(std::uint64_t id, bool accepted, const std::string& reason, Refusal code) {
  Stmt s(prepare("UPDATE commands SET answer = ?, reason = ?, code = ? WHERE id = ?"));
  bind_text(s.get(), 1, accepted ? "accepted" : "rejected");
  bind_text(s.get(), 2, reason);
  if (code == Refusal::kNone)
    sqlite3_bind_null(s.get(), 3);
  else
    bind_text(s.get(), 3, std::string(to_string(code)));
  sqlite3_bind_int64(s.get(), 4, static_cast<sqlite3_int64>(id));
  if (sqlite3_step(s.get()) != SQLITE_DONE)
    throw StoreError(fmt::format("{}: cannot record the answer: {}", path_, sqlite3_errmsg(db_)));
}

void SqliteStore::complete_command(std::uint64_t id, Completion c, const std::string& reason) {
  Stmt s(prepare("UPDATE commands SET completion = ?, completion_reason = ? WHERE id = ?"));
  bind_text(s.get(), 1, std::string(to_string(c)));
  bind_text(s.get(), 2, reason);
  sqlite3_bind_int64(s.get(), 3, static_cast<sqlite3_int64>(id));
  sqlite3_step(s.get());
}

std::uint64_t SqliteStore::add_event(const Event& e, const std::string& axis) {
  Stmt s(
      prepare("INSERT INTO events (time, kind, command, completion, axis, value, limit_value, text, code) "
              "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)"));
  sqlite3_bind_double(s.get(), 1, e.time);
  bind_text(s.get(), 2, std::string(to_string(e.kind)));
  if (e.command)
    sqlite3_bind_int64(s.get(), 3, static_cast<sqlite3_int64>(e.command));
  else
    sqlite3_bind_null(s.get(), 3);
  bind_text(s.get(), 4, std::string(to_string(e.completion)));
  bind_text(s.get(), 5, axis);
  sqlite3_bind_double(s.get(), 6, e.value);
  sqlite3_bind_double(s.get(), 7, e.limit);
  bind_text(s.get(), 8, e.text);
  if (e.refusal == Refusal::kNone)
    sqlite3_bind_null(s.get(), 9);
  else
    bind_text(s.get(), 9, std::string(to_string(e.refusal)));
  if (sqlite3_step(s.get()) != SQLITE_DONE)
    throw StoreError(fmt::format("{}: cannot record the event: {}", path_, sqlite3_errmsg(db_)));
  return static_cast<std::uint64_t>(sqlite3_last_insert_rowid(db_));
}

void SqliteStore::add_samples(const std::vector<Sample>& samples, const std::vector<std::string>& names) {
  if (samples.empty()) return;
  const bool own = sqlite3_get_autocommit(db_) != 0;  // inside the caller's transaction, or one of its own
  if (own) exec("BEGIN");
  Stmt s(prepare("INSERT INTO telemetry VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"));
  for (const Sample& q : samples)
    for (int i = 0; i < q.axes; ++i) {
      const AxisStatus& a = q.axis[static_cast<std::size_t>(i)];
      sqlite3_reset(s.get());
      sqlite3_bind_double(s.get(), 1, q.time);
      bind_text(s.get(), 2, names[static_cast<std::size_t>(i)]);
      const double v[] = {a.demand, a.actual,      a.error,       a.speed,        a.current,
                          a.torque, a.temperature, a.user_offset, a.system_offset};
      for (int k = 0; k < 9; ++k) sqlite3_bind_double(s.get(), 3 + k, v[k]);
      sqlite3_bind_int(s.get(), 12,
                       (a.limits.prelimit_negative ? 1 : 0) | (a.limits.prelimit_positive ? 2 : 0) |
                           (a.limits.final_negative ? 4 : 0) | (a.limits.final_positive ? 8 : 0));
      bind_text(s.get(), 13, std::string(to_string(a.drive)));
      bind_text(s.get(), 14, std::string(to_string(q.summary)));
      bind_text(s.get(), 15, std::string(to_string(q.motion)));
      if (std::isnan(q.elevation))
        sqlite3_bind_null(s.get(), 16);
      else
        sqlite3_bind_double(s.get(), 16, q.elevation);
      sqlite3_step(s.get());
    }
  s.reset();
  if (own) exec("COMMIT");
}

// ---- the reads: a pool of read connections ----------------------------------------------------------------

struct SqliteStore::Reader {
  sqlite3* db = nullptr;
  std::string path;
  std::map<std::string, sqlite3_stmt*, std::less<>> cache;
  ~Reader() {
    for (auto& [sql, st] : cache) sqlite3_finalize(st);
    sqlite3_close(db);
  }
  sqlite3_stmt* prepare(const char* sql) {
    const auto it = cache.find(sql);
    if (it != cache.end()) return it->second;
    sqlite3_stmt* s = nullptr;
    if (sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT, &s, nullptr) != SQLITE_OK)
      throw StoreError(fmt::format("{}: {}: {}", path, sql, sqlite3_errmsg(db)));
    cache.emplace(sql, s);
    return s;
  }
  /// sqlite3_step, a failure thrown (a read that ends early is an error, never a short answer).
  int step(sqlite3_stmt* s) {
    const int rc = sqlite3_step(s);
    if (rc != SQLITE_ROW && rc != SQLITE_DONE)
      throw StoreError(fmt::format("{}: read: {}", path, sqlite3_errmsg(db)));
    return rc;
  }
};

/// A read connection for the length of one read, given back by the destructor.
class SqliteStore::Lease {
 public:
  Lease(SqliteStore& s, std::unique_ptr<Reader> r) : s_(&s), r_(std::move(r)) {}
  Lease(Lease&& o) noexcept : s_(o.s_), r_(std::move(o.r_)) {}
  Lease& operator=(Lease&&) = delete;
  ~Lease() {
    if (!r_) return;
    std::lock_guard<std::mutex> lock(s_->readers_mutex_);
    s_->idle_readers_.push_back(std::move(r_));
    s_->reader_free_.notify_one();
  }
  Reader* operator->() const { return r_.get(); }
  sqlite3_stmt* prepare(const char* sql) { return r_->prepare(sql); }
  int step(sqlite3_stmt* st) { return r_->step(st); }

 private:
  SqliteStore* s_;
  std::unique_ptr<Reader> r_;
};

SqliteStore::Lease SqliteStore::lease() {
  std::unique_lock<std::mutex> lock(readers_mutex_);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(kReaderWait);
  while (idle_readers_.empty() && readers_open_ >= kReaders)
    if (reader_free_.wait_until(lock, deadline) == std::cv_status::timeout && idle_readers_.empty())
      throw StoreError(fmt::format("{}: every one of the {} read connections was busy for {} s", path_,
                                   kReaders, kReaderWait));
  if (!idle_readers_.empty()) {
    std::unique_ptr<Reader> r = std::move(idle_readers_.back());
    idle_readers_.pop_back();
    return Lease(*this, std::move(r));
  }
  ++readers_open_;
  lock.unlock();
  auto r = std::make_unique<Reader>();
  r->path = path_;
  // Read-only: a read can never write the record, whatever its SQL.
  if (sqlite3_open_v2(path_.c_str(), &r->db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    const std::string why = r->db ? sqlite3_errmsg(r->db) : "out of memory";
    r.reset();
    std::lock_guard<std::mutex> relock(readers_mutex_);
    --readers_open_;
    reader_free_.notify_one();
    throw StoreError(fmt::format("{}: cannot open the record for reading: {}", path_, why));
  }
  sqlite3_busy_timeout(r->db, 2000);
  sqlite3_exec(r->db, "PRAGMA cache_size=-1024", nullptr, nullptr, nullptr);  // 1 MiB, as the writer's
  return Lease(*this, std::move(r));
}

nlohmann::json SqliteStore::command(std::uint64_t id) {
  Lease r = lease();
  Stmt s(
      r.prepare("SELECT id, time, command, args, front, who, answer, reason, completion, completion_reason, "
              "code FROM commands WHERE id = ?"));
  sqlite3_bind_int64(s.get(), 1, static_cast<sqlite3_int64>(id));
  if (r.step(s.get()) != SQLITE_ROW) return nullptr;
  nlohmann::json j = {{"id", sqlite3_column_int64(s.get(), 0)},
                      {"time", sqlite3_column_double(s.get(), 1)},
                      {"command", text(s.get(), 2)},
                      {"args", nlohmann::json::parse(text(s.get(), 3), nullptr, false)},
                      {"front", text(s.get(), 4)},
                      {"who", text(s.get(), 5)},
                      {"answer", text(s.get(), 6)}};
  if (!text(s.get(), 7).empty()) j["reason"] = text(s.get(), 7);
  const std::string c = text(s.get(), 8);
  j["completion"] = c.empty() ? nlohmann::json(nullptr) : nlohmann::json(c);
  if (!text(s.get(), 9).empty()) j["completion_reason"] = text(s.get(), 9);
  if (!text(s.get(), 10).empty()) j["code"] = text(s.get(), 10);
  return j;
}

std::uint64_t SqliteStore::last_event_id() {
  Lease r = lease();
  Stmt s(r.prepare("SELECT MAX(id) FROM events"));
  if (r.step(s.get()) != SQLITE_ROW || sqlite3_column_type(s.get(), 0) == SQLITE_NULL) return 0;
  return static_cast<std::uint64_t>(sqlite3_column_int64(s.get(), 0));
}

nlohmann::json SqliteStore::events_since(std::uint64_t id, int limit) {
  Lease r = lease();
  Stmt s(
      r.prepare("SELECT id, time, kind, command, completion, axis, value, limit_value, text, code FROM events "
              "WHERE id > ? ORDER BY id LIMIT ?"));
  sqlite3_bind_int64(s.get(), 1, static_cast<sqlite3_int64>(id));
  sqlite3_bind_int(s.get(), 2, limit);
  nlohmann::json out = nlohmann::json::array();
  while (r.step(s.get()) == SQLITE_ROW) {
    nlohmann::json j = {{"id", sqlite3_column_int64(s.get(), 0)},
                        {"time", sqlite3_column_double(s.get(), 1)},
                        {"kind", text(s.get(), 2)},
                        {"text", text(s.get(), 8)}};
    if (sqlite3_column_type(s.get(), 3) != SQLITE_NULL) j["command"] = sqlite3_column_int64(s.get(), 3);
    if (!text(s.get(), 4).empty()) j["completion"] = text(s.get(), 4);
    if (!text(s.get(), 5).empty()) j["axis"] = text(s.get(), 5);
    if (!text(s.get(), 9).empty()) j["code"] = text(s.get(), 9);
    if (j["kind"] == "fault" || j["kind"] == "warning") {
      j["value"] = sqlite3_column_double(s.get(), 6);
      j["limit"] = sqlite3_column_double(s.get(), 7);
    }
    out.push_back(std::move(j));
  }
  return out;
}

namespace {
// A row of the SELECT below (rowid first) as JSON, in the API's units.
nlohmann::json telemetry_row(sqlite3_stmt* s) {
  auto mm = [&](int c) { return units::m_to_mm(sqlite3_column_double(s, c)); };
  return {{"time", sqlite3_column_double(s, 1)},
          {"axis", text(s, 2)},
          {"demand_mm", mm(3)},
          {"actual_mm", mm(4)},
          {"error_mm", mm(5)},
          {"speed_mm_s", mm(6)},
          {"current_a", sqlite3_column_double(s, 7)},
          {"torque_nm", sqlite3_column_double(s, 8)},
          {"winding_temperature_c", units::kelvin_to_celsius(sqlite3_column_double(s, 9))},
          {"user_offset_mm", mm(10)},
          {"system_offset_mm", mm(11)},
          {"limit_switches", sqlite3_column_int(s, 12)},
          {"drive_status", text(s, 13)},
          {"summary_state", text(s, 14)},
          {"motion_state", text(s, 15)},
          {"elevation_deg", sqlite3_column_type(s, 16) == SQLITE_NULL
                                ? nlohmann::json(nullptr)
                                : nlohmann::json(units::rad_to_deg(sqlite3_column_double(s, 16)))}};
}

// A page's cursor: "TIME@ROWID", the last row returned (TIME printed to round-trip exactly): the next page
// starts after it in (time, rowid) order.
struct Cursor {
  double time = 0;
  std::int64_t rowid = std::numeric_limits<std::int64_t>::min();
};
std::string to_string(const Cursor& c) { return fmt::format("{}@{}", c.time, c.rowid); }
Cursor parse_cursor(const std::string& s) {
  Cursor c;
  const std::size_t at = s.find('@');
  const char* end = s.data() + s.size();
  bool ok = at != std::string::npos && at > 0;
  if (ok) {
    const auto t = std::from_chars(s.data(), s.data() + at, c.time);
    const auto r = std::from_chars(s.data() + at + 1, end, c.rowid);
    ok = t.ec == std::errc() && t.ptr == s.data() + at && r.ec == std::errc() && r.ptr == end &&
         std::isfinite(c.time);
  }
  if (!ok)
    throw InputError(fmt::format("after = '{}' is not a cursor of this API (TIME@ROWID, the `next` of a page)",
                                 s.substr(0, 80)));
  return c;
}
}  // namespace

TelemetryPage SqliteStore::telemetry(const TelemetryQuery& q) {
  if (q.limit < 1 || q.limit > TelemetryQuery::kMaxRows)
    throw InputError(fmt::format("limit = {} is outside [1, {}] rows", q.limit, TelemetryQuery::kMaxRows));
  if (!(q.interval >= 0) || !std::isfinite(q.interval))
    throw InputError(fmt::format("interval_s = {} is not a duration", q.interval));
  // The axes as ",AX,AY," for instr(): the filter in the SQL, so that a page is `limit` rows of them.
  std::string axes;
  for (const std::string& a : q.axes) axes += "," + a;
  if (!axes.empty()) axes += ",";
  const bool resumed = !q.after.empty();
  const Cursor from = resumed ? parse_cursor(q.after) : Cursor{q.from};
  Lease r = lease();
  TelemetryPage page;
  // The rows after a cursor at one time, or (no cursor) from a time on, in (time, rowid) order. The lower
  // bound on time is the cursor's own, so that the index seeks to it (a page costs its rows, not the span
  // before it).
  Stmt s(r.prepare(
      "SELECT rowid, time, axis, demand, actual, error, speed, current, torque, temperature, user_offset, "
      "system_offset, limit_switches, drive_status, summary_state, motion_state, elevation FROM telemetry "
      "WHERE time >= ?1 AND time <= ?2 AND (time > ?1 OR rowid > ?3) AND (?4 = '' OR instr(?4, ',' || axis "
      "|| ',') > 0) ORDER BY time, rowid LIMIT ?5"));
  auto run = [&](Cursor c, double to, int n) {
    sqlite3_reset(s.get());
    sqlite3_bind_double(s.get(), 1, std::max(c.time, q.from));
    sqlite3_bind_double(s.get(), 2, to);
    sqlite3_bind_int64(s.get(), 3, c.time < q.from ? std::numeric_limits<std::int64_t>::min() : c.rowid);
    bind_text(s.get(), 4, axes);
    sqlite3_bind_int(s.get(), 5, n);
  };
  Cursor last = from;
  if (q.interval <= 0) {
    // Every row: one more than the page asked for tells whether a next page exists.
    run(from, q.to, q.limit + 1);
    while (r.step(s.get()) == SQLITE_ROW) {
      if (static_cast<int>(page.rows.size()) == q.limit) {
        page.next = to_string(last);
        break;
      }
      page.rows.push_back(telemetry_row(s.get()));
      last = {sqlite3_column_double(s.get(), 1), sqlite3_column_int64(s.get(), 0)};
    }
    return page;
  }
  // Decimated: the rows of one sample (one time), then a seek to the first sample at or after that time
  // plus the interval. A cursor inside a sample (a page ended in it) finishes that sample first.
  double sample = resumed ? from.time : std::numeric_limits<double>::quiet_NaN();
  Cursor c = from;
  if (!resumed) c = Cursor{q.from};  // the first sample at or after `from`
  while (true) {
    if (std::isnan(sample)) {
      // The seek: the first row from c on.
      run(c, q.to, 1);
      if (r.step(s.get()) != SQLITE_ROW) return page;  // the range is done
      sample = sqlite3_column_double(s.get(), 1);
      c = Cursor{sample};
    }
    // The sample's rows after c.
    run(c, sample, q.limit + 1 - static_cast<int>(page.rows.size()));
    while (r.step(s.get()) == SQLITE_ROW) {
      if (static_cast<int>(page.rows.size()) == q.limit) {
        page.next = to_string(last);
        return page;
      }
      page.rows.push_back(telemetry_row(s.get()));
      last = {sample, sqlite3_column_int64(s.get(), 0)};
    }
    if (static_cast<int>(page.rows.size()) == q.limit) {
      // The page is full at the end of a sample: a next page only if a sample follows.
      run(Cursor{sample + q.interval}, q.to, 1);
      if (r.step(s.get()) == SQLITE_ROW) page.next = to_string(last);
      return page;
    }
    c = Cursor{sample + q.interval};
    sample = std::numeric_limits<double>::quiet_NaN();
  }
}

std::string telemetry_csv_header() {
  return "time,axis,demand_mm,actual_mm,error_mm,speed_mm_s,current_a,torque_nm,winding_temperature_c,"
         "summary_state,motion_state,elevation_deg\n";
}

std::string telemetry_csv_row(const nlohmann::json& r) {
  return fmt::format("{:.3f},{},{:.6f},{:.6f},{:.6f},{:.6f},{:.4f},{:.4f},{:.3f},{},{},{}\n",
                     r["time"].get<double>(), r["axis"].get<std::string>(), r["demand_mm"].get<double>(),
                     r["actual_mm"].get<double>(), r["error_mm"].get<double>(), r["speed_mm_s"].get<double>(),
                     r["current_a"].get<double>(), r["torque_nm"].get<double>(),
                     r["winding_temperature_c"].get<double>(), r["summary_state"].get<std::string>(),
                     r["motion_state"].get<std::string>(),
                     r["elevation_deg"].is_null() ? std::string()
                                                  : fmt::format("{:.6f}", r["elevation_deg"].get<double>()));
}

nlohmann::json SqliteStore::position_at(double time) {
  Lease r = lease();
  // The sample times just before (or at) and just after `time`.
  Stmt a(r.prepare("SELECT MAX(time) FROM telemetry WHERE time <= ?"));
  sqlite3_bind_double(a.get(), 1, time);
  Stmt b(r.prepare("SELECT MIN(time) FROM telemetry WHERE time >= ?"));
  sqlite3_bind_double(b.get(), 1, time);
  if (r.step(a.get()) != SQLITE_ROW || sqlite3_column_type(a.get(), 0) == SQLITE_NULL ||
      r.step(b.get()) != SQLITE_ROW || sqlite3_column_type(b.get(), 0) == SQLITE_NULL)
    return nullptr;
  const double t0 = sqlite3_column_double(a.get(), 0), t1 = sqlite3_column_double(b.get(), 0);
  const double f = t1 > t0 ? (time - t0) / (t1 - t0) : 0.0;
  Stmt q(
      r.prepare("SELECT time, axis, demand, actual FROM telemetry WHERE time = ? OR time = ? ORDER BY rowid"));
  sqlite3_bind_double(q.get(), 1, t0);
  sqlite3_bind_double(q.get(), 2, t1);
  std::map<std::string, std::array<double, 4>> v;  // demand0, actual0, demand1, actual1
  std::vector<std::string> order;
  while (r.step(q.get()) == SQLITE_ROW) {
    const std::string axis = text(q.get(), 1);
    if (!v.count(axis)) order.push_back(axis);
    auto& x = v[axis];
    const int k = sqlite3_column_double(q.get(), 0) == t0 ? 0 : 2;
    x[static_cast<std::size_t>(k)] = sqlite3_column_double(q.get(), 2);
    x[static_cast<std::size_t>(k + 1)] = sqlite3_column_double(q.get(), 3);
    if (t0 == t1) {
      x[2] = x[0];
      x[3] = x[1];
    }
  }
  nlohmann::json axes = nlohmann::json::array();
  for (const std::string& n : order) {
    const auto& x = v[n];
    axes.push_back({{"name", n},
                    {"demand_mm", units::m_to_mm(x[0] + f * (x[2] - x[0]))},
                    {"actual_mm", units::m_to_mm(x[1] + f * (x[3] - x[1]))}});
  }
  return {{"time", time}, {"from_samples", {t0, t1}}, {"axes", axes}};
}

std::map<std::string, double> SqliteStore::last_positions() {
  Lease r = lease();
  Stmt s(r.prepare("SELECT axis, actual FROM telemetry WHERE time = (SELECT MAX(time) FROM telemetry)"));
  std::map<std::string, double> out;
  while (r.step(s.get()) == SQLITE_ROW)
    if (sqlite3_column_type(s.get(), 1) != SQLITE_NULL) out[text(s.get(), 0)] = sqlite3_column_double(s.get(), 1);
  return out;
}

void SqliteStore::retain(double before) {
  Stmt a(prepare("DELETE FROM telemetry WHERE time < ?"));
  sqlite3_bind_double(a.get(), 1, before);
  sqlite3_step(a.get());
  Stmt b(prepare("DELETE FROM events WHERE time < ?"));
  sqlite3_bind_double(b.get(), 1, before);
  sqlite3_step(b.get());
}

}  // namespace dishmotion::service
