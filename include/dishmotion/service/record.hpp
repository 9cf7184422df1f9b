#pragma once
/// @file
/// The record (spec service.md §5): every command (who, which front, arguments, answer, completion), every
/// event, and the telemetry samples, in SQLite in WAL mode. Commands and events are committed before they are
/// acknowledged (synchronous=FULL); telemetry in batches, one transaction each. After a kill -9 or a power
/// cut the file opens, passes PRAGMA integrity_check and holds every acknowledged command and event.
/// Retention by age. One interface (`Store`) so that a time-series back-end can be added.
///
/// Times are seconds since 1970-01-01 UTC (REAL); positions are stored in SI (m, m/s, A, N·m, K); the API
/// and the export convert at the edge.
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "dishmotion/service/controller.hpp"

struct sqlite3;
struct sqlite3_stmt;

namespace dishmotion::service {

/// One page of a telemetry read (Store::telemetry): a bounded number of rows, and where the next page starts.
struct TelemetryQuery {
  double from = 0, to = 0;         ///< [s since 1970], both included
  std::vector<std::string> axes;   ///< the axes named (every axis when empty)
  /// The largest page (~0.7 MB of JSON). Larger pages delayed the loop: one 3.5 MB page written to a loopback
  /// socket held the CPU long enough to make the control loop late by milliseconds (docs/service.md, Queries).
  static constexpr int kMaxRows = 2000;
  int limit = kMaxRows;            ///< rows in this page, 1 … kMaxRows
  double interval = 0;             ///< [s] > 0: decimated (one row per axis per interval, below)
  std::string after;               ///< the previous page's `next` ("" for the first page)
};
struct TelemetryPage {
  nlohmann::json rows = nlohmann::json::array();
  /// The cursor of the next page (the same query with `after` = this); empty when this page ends the range.
  std::string next;
};

class Store {
 public:
  virtual ~Store() = default;
  /// A transaction around several writes (a command and its answer): committed by commit(), durable when
  /// commit() returns. `durable` false (the recorder's batches): committed without waiting for the disk, made
  /// durable by the next sync() (or by any durable commit after it).
  virtual void begin(bool durable = true) = 0;
  virtual void commit() = 0;
  virtual void rollback() = 0;
  /// A command as it arrives, before it is answered; its id.
  virtual std::uint64_t add_command(double time, const std::string& command, const std::string& args_json,
                                    const std::string& front, const std::string& who) = 0;
  /// `code`: why it was refused (kNone when accepted).
  virtual void answer_command(std::uint64_t id, bool accepted, const std::string& reason, Refusal code) = 0;
  virtual void complete_command(std::uint64_t id, Completion c, const std::string& reason) = 0;
  /// The event's id.
  virtual std::uint64_t add_event(const Event& e, const std::string& axis_name) = 0;
  virtual void add_samples(const std::vector<Sample>& samples,
                           const std::vector<std::string>& axis_names) = 0;
  // The reads. Committed data only; thread-safe, beside the writes and each other, without the caller's
  // lock (SqliteStore: each on a read connection of its own, which WAL never makes wait for the writer nor
  // the writer for it).
  /// Null when there is no such command.
  virtual nlohmann::json command(std::uint64_t id) = 0;
  /// The events after `id`, oldest first, at most `limit` (the next page: since = the last one's id).
  virtual nlohmann::json events_since(std::uint64_t id, int limit) = 0;
  /// The id of the latest event (0: none).
  virtual std::uint64_t last_event_id() = 0;
  /// One page of rows (time, axis, …) over [from, to] for the axes named, in the order recorded. With
  /// `interval` > 0 [s], decimated for plots of long spans: the first sample at or after `from`, then the
  /// first at or after each kept sample's time plus `interval` (every row of a sample kept: one per axis).
  /// The cost of a page is that of its rows (an index seek per decimated sample), whatever the span.
  /// InputError for a limit outside [1, kMaxRows] or a malformed cursor.
  virtual TelemetryPage telemetry(const TelemetryQuery& query) = 0;
  /// Every axis's actual and demand positions at `time`, interpolated linearly between the two recorded
  /// samples around it; null when the record does not hold samples on both sides.
  virtual nlohmann::json position_at(double time) = 0;
  /// The actual positions [m] of the latest sample, by axis name (empty when the record holds none): where
  /// simulated drives resume after a restart.
  virtual std::map<std::string, double> last_positions() = 0;
  /// Deletes telemetry and events older than `before`.
  virtual void retain(double before) = 0;
  /// Moves what is durable in the log into the main file (SQLite's WAL checkpoint), outside any command's
  /// commit. Called by the recorder, without the store's lock.
  virtual void checkpoint() {}
  /// Makes every commit so far durable (the log to the disk), without the store's lock: thread-safe against
  /// the other calls.
  virtual void sync() {}
};

/// A transaction on a store: begun by the constructor, rolled back by the destructor unless committed (a
/// failed write leaves none open).
class Transaction {
 public:
  explicit Transaction(Store& s, bool durable = true) : s_(s) { s_.begin(durable); }
  ~Transaction() {
    if (!done_) s_.rollback();
  }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit() {
    s_.commit();
    done_ = true;
  }

 private:
  Store& s_;
  bool done_ = false;
};

class SqliteStore final : public Store {
 public:
  /// Opens (creating) `path`. Throws InputError naming the file when SQLite cannot.
  explicit SqliteStore(const std::string& path);
  ~SqliteStore() override;
  SqliteStore(const SqliteStore&) = delete;
  SqliteStore& operator=(const SqliteStore&) = delete;

  void begin(bool durable = true) override;
  void commit() override;
  void rollback() override;
  std::uint64_t add_command(double time, const std::string& command, const std::string& args_json,
                            const std::string& front, const std::string& who) override;
  void answer_command(std::uint64_t id, bool accepted, const std::string& reason, Refusal code) override;
  void complete_command(std::uint64_t id, Completion c, const std::string& reason) override;
  std::uint64_t add_event(const Event& e, const std::string& axis_name) override;
  void add_samples(const std::vector<Sample>& samples, const std::vector<std::string>& axis_names) override;
  nlohmann::json command(std::uint64_t id) override;
  nlohmann::json events_since(std::uint64_t id, int limit) override;
  std::uint64_t last_event_id() override;
  TelemetryPage telemetry(const TelemetryQuery& query) override;
  nlohmann::json position_at(double time) override;
  std::map<std::string, double> last_positions() override;
  void retain(double before) override;
  /// On a connection of its own: thread-safe against the other calls (SQLite serialises them).
  void checkpoint() override;
  /// The log's bound [pages of 4 KiB: 64 MiB]: above it a checkpoint truncates the log (checkpoint()).
  static constexpr int kMaxLogFrames = 16384;
  /// fdatasync of the WAL file (what synchronous=FULL does inside a commit).
  void sync() override;
  /// Read connections open at most at once; a read beyond them waits for one (StoreError after kReaderWait).
  static constexpr int kReaders = 4;
  static constexpr double kReaderWait = 10.0;  ///< [s]

 private:
  struct Reader;
  class Lease;
  Lease lease();
  void exec(const char* sql);
  sqlite3_stmt* prepare(const char* sql);
  std::mutex readers_mutex_;
  std::condition_variable reader_free_;
  std::vector<std::unique_ptr<Reader>> idle_readers_;
  int readers_open_ = 0;
  sqlite3* db_ = nullptr;
  sqlite3* checkpointer_ = nullptr;  ///< the checkpoints' connection (the recorder's thread)
  bool durable_ = true;              ///< of the open transaction
  int wal_fd_ = -1;                  ///< the WAL file, for sync()
  std::atomic<std::uint64_t> durable_commits_{0},
      batch_mark_{0};  ///< sync() skips what a commit made durable
  std::string path_;
  std::map<std::string, sqlite3_stmt*, std::less<>> cache_;  ///< prepared statements by their SQL
};

/// Event → JSON (units at the edge: mm where the value is a length).
nlohmann::json event_json(std::uint64_t id, const Event& e, const std::string& axis_name);

/// Telemetry rows (Store::telemetry's JSON) as CSV, the one format of the API and of the CLI's export: the
/// header line, and one line per row.
std::string telemetry_csv_header();
std::string telemetry_csv_row(const nlohmann::json& row);

}  // namespace dishmotion::service
