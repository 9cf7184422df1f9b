// DishmotionArray (devices.hpp, docs/tango.md): positioner devices commanded together through a Tango::Group
// (parallel, asynchronous calls), each member's answer or refusal reported under its name.

#include <fmt/format.h>

#include <algorithm>

#include "devices.hpp"

namespace dishmotion::tango {

namespace {

// A positioner's call takes at most its HTTP timeout (2.5 s); the group waits a little longer.
constexpr int kGroupTimeoutMs = 4000;

// Most severe first: the array's state is that of its most severe member (docs/tango.md).
int severity(Tango::DevState s) {
  switch (s) {
    case Tango::FAULT:
      return 0;
    case Tango::UNKNOWN:
      return 1;
    case Tango::ALARM:
      return 2;
    case Tango::MOVING:
      return 3;
    case Tango::DISABLE:
      return 4;
    case Tango::STANDBY:
      return 5;
    case Tango::ON:
      return 7;
    default:
      return 6;
  }
}

std::string first_error(const Tango::DevErrorList& errors) {
  return errors.length() ? std::string(errors[0].desc.in()) : std::string("no reason given");
}

}  // namespace

OwnEndpoint& own_endpoint() {
  static OwnEndpoint e;
  return e;
}

Array::Array(Tango::DeviceClass* cls, const std::string& name) : TANGO_BASE_CLASS(cls, name.c_str()) {
  init_device();
}

Array::~Array() { delete_device(); }

void Array::init_device() {
  names_.clear();
  fqdn_.clear();
  if (Tango::Util::_UseDb) {  // -nodb has no properties: an array without members
    Tango::DbData data;
    data.push_back(Tango::DbDatum("Positioners"));
    get_db_device()->get_property(data);
    if (!data[0].is_empty()) data[0] >> names_;
  }
  // Without a Tango database, a member named without tango://HOST:PORT/ is one of this server's devices.
  const bool no_db = !Tango::Util::_UseDb || Tango::Util::_FileDb;
  for (const auto& n : names_) {
    if (n.rfind("tango://", 0) == 0 || !no_db || own_endpoint().port.empty())
      fqdn_.push_back(n);
    else
      fqdn_.push_back(fmt::format("tango://{}:{}/{}#dbase=no", own_endpoint().host, own_endpoint().port, n));
  }
  group_ = std::make_unique<Tango::Group>(get_name());
  for (const auto& n : fqdn_) group_->add(n);
  group_->set_timeout_millis(kGroupTimeoutMs);
  s_names_ = names_;
  p_names_.resize(s_names_.size());
  for (std::size_t i = 0; i < s_names_.size(); ++i) p_names_[i] = const_cast<char*>(s_names_[i].c_str());
}

void Array::delete_device() { group_.reset(); }

std::vector<Array::Member> Array::poll() {
  std::vector<Member> out(names_.size());
  for (std::size_t i = 0; i < names_.size(); ++i) out[i].name = names_[i];
  if (!group_ || names_.empty()) return out;
  // State and Status of every member, in parallel; a member that does not answer is UNKNOWN with the reason.
  const long id_state = group_->command_inout_asynch("State");
  const long id_status = group_->command_inout_asynch("Status");
  Tango::GroupCmdReplyList states = group_->command_inout_reply(id_state, kGroupTimeoutMs);
  Tango::GroupCmdReplyList statuses = group_->command_inout_reply(id_status, kGroupTimeoutMs);
  for (std::size_t i = 0; i < out.size() && i < states.size(); ++i) {
    auto& r = states[i];
    if (r.has_failed()) {
      out[i].state = Tango::UNKNOWN;
      out[i].status = first_error(r.get_err_stack());
      continue;
    }
    Tango::DevState st;
    r.get_data() >> st;
    out[i].state = st;
    if (i < statuses.size() && !statuses[i].has_failed()) {
      std::string text;
      statuses[i].get_data() >> text;
      out[i].status = text.substr(0, text.find('\n'));
    }
  }
  return out;
}

Tango::DevState Array::dev_state() {
  const auto members = poll();
  Tango::DevState worst = members.empty() ? Tango::UNKNOWN : Tango::ON;
  for (const auto& m : members)
    if (severity(m.state) < severity(worst)) worst = m.state;
  set_state(worst);
  return worst;
}

Tango::ConstDevString Array::dev_status() {
  const auto members = poll();
  if (members.empty()) {
    status_ = "No positioners (the Positioners property names them)";
  } else {
    status_ = fmt::format("{} positioners", members.size());
    for (const auto& m : members)
      status_ += fmt::format("\n{}: {} ({})", m.name, Tango::DevStateName[m.state], m.status);
  }
  set_status(status_);
  return status_.c_str();
}

void Array::read_Positioners(Tango::Attribute& a) {
  a.set_value(p_names_.data(), static_cast<long>(p_names_.size()));
}

void Array::read_PositionerStates(Tango::Attribute& a) {
  const auto members = poll();
  s_states_.clear();
  for (const auto& m : members) s_states_.emplace_back(Tango::DevStateName[m.state]);
  p_states_.resize(s_states_.size());
  for (std::size_t i = 0; i < s_states_.size(); ++i) p_states_[i] = const_cast<char*>(s_states_[i].c_str());
  a.set_value(p_states_.data(), static_cast<long>(p_states_.size()));
}

std::vector<std::string> Array::all(const std::string& origin, const std::string& command,
                                    const Tango::DeviceData& argument, bool with_argument) {
  if (!group_ || names_.empty())
    Tango::Except::throw_exception("DISHMOTION_NO_POSITIONERS", "The Positioners property names no device",
                                   origin);
  Tango::GroupCmdReplyList replies =
      with_argument ? group_->command_inout(command, argument) : group_->command_inout(command);
  std::vector<std::string> answers, accepted;
  std::vector<std::pair<std::string, Tango::DevError>> refused;
  for (std::size_t i = 0; i < replies.size(); ++i) {
    auto& r = replies[i];
    const std::string name = i < names_.size() ? names_[i] : r.dev_name();
    if (r.has_failed()) {
      const Tango::DevErrorList& e = r.get_err_stack();
      Tango::DevError err;
      err.reason = Tango::string_dup(e.length() ? e[0].reason.in() : "DISHMOTION_NO_ANSWER");
      err.desc = Tango::string_dup(fmt::format("{}: {}", name, first_error(e)).c_str());
      err.origin = Tango::string_dup(e.length() ? e[0].origin.in() : origin.c_str());
      err.severity = Tango::ERR;
      refused.emplace_back(name, err);
      continue;
    }
    std::string answer;
    r.get_data() >> answer;
    answers.push_back(fmt::format("{}: {}", name, answer));
    accepted.push_back(name);
  }
  if (refused.empty()) return answers;
  std::string who;
  for (const auto& r : refused) who += fmt::format("{}{}", who.empty() ? "" : "; ", r.second.desc.in());
  std::string yes;
  for (const auto& n : accepted) yes += (yes.empty() ? "" : ", ") + n;
  Tango::DevErrorList errors;
  errors.length(static_cast<CORBA::ULong>(refused.size() + 1));
  errors[0].reason = Tango::string_dup("DISHMOTION_ARRAY_REFUSED");
  errors[0].desc = Tango::string_dup(
      fmt::format("{} refused by {} of {} positioners: {}. Accepted{}", command, refused.size(),
                  names_.size(), who, yes.empty() ? ": none" : " (and being carried out) by " + yes)
          .c_str());
  errors[0].origin = Tango::string_dup(origin.c_str());
  errors[0].severity = Tango::ERR;
  for (std::size_t i = 0; i < refused.size(); ++i)
    errors[static_cast<CORBA::ULong>(i + 1)] = refused[i].second;
  throw Tango::DevFailed(errors);
}

}  // namespace dishmotion::tango
