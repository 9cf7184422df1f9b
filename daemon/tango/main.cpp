// DishmotionDS: the Tango device server of dishmotion (docs/tango.md). Its classes are DishmotionPositioner
// (one device per antenna, a client of that antenna's dishmotiond) and DishmotionArray.
//
//   DishmotionDS INSTANCE                                      with a Tango database (TANGO_HOST)
//   DishmotionDS INSTANCE -file=FILE -ORBendPoint giop:tcp:127.0.0.1:PORT     with a property file
//   DishmotionDS INSTANCE -nodb -dlist a/b/1 -ORBendPoint giop:tcp:127.0.0.1:PORT   (default properties)

#include <iostream>
#include <string>

#include "devices.hpp"

namespace {

// -ORBendPoint giop:tcp:HOST:PORT (omniORB's option, also as -ORBendPoint=…): the address the array device
// uses for this server's own members when there is no database.
dishmotion::tango::OwnEndpoint endpoint_of(int argc, char* argv[]) {
  std::string value;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-ORBendPoint" && i + 1 < argc) value = argv[i + 1];
    if (a.rfind("-ORBendPoint=", 0) == 0) value = a.substr(13);
  }
  const std::string prefix = "giop:tcp:";
  if (value.rfind(prefix, 0) != 0) return {};
  value = value.substr(prefix.size());
  const auto colon = value.rfind(':');
  if (colon == std::string::npos) return {};
  return {value.substr(0, colon), value.substr(colon + 1)};
}

// Tango 9.3's file database fails the whole server on a class it has no device for: with a property file,
// only the classes it lists devices of are created.
bool listed(const char* cls) {
  if (!Tango::Util::_FileDb) return true;
  try {
    Tango::Util* tg = Tango::Util::instance();
    std::vector<std::string> devices;
    std::string server = tg->get_ds_name(), name = cls;
    tg->get_database()->get_device_name(server, name) >> devices;
    return !devices.empty();
  } catch (const Tango::DevFailed&) {
    return false;
  }
}

}  // namespace

// -nodb: -dlist names the devices of the last class created, and an array needs its Positioners property, so
// that mode serves positioners only.
void Tango::DServer::class_factory() {
  if (listed("DishmotionPositioner"))
    add_class(dishmotion::tango::PositionerClass::instance("DishmotionPositioner"));
  if (Tango::Util::_UseDb && listed("DishmotionArray"))
    add_class(dishmotion::tango::ArrayClass::instance("DishmotionArray"));
}

int main(int argc, char* argv[]) {
  try {
    dishmotion::tango::own_endpoint() = endpoint_of(argc, argv);
    Tango::Util* tg = Tango::Util::init(argc, argv);
    tg->server_init(false);
    std::cout << "Ready to accept request" << std::endl;
    tg->server_run();
  } catch (const std::bad_alloc&) {
    std::cerr << "DishmotionDS: out of memory" << std::endl;
    return 1;
  } catch (const CORBA::Exception& e) {
    Tango::Except::print_exception(e);
    return 1;
  }
  Tango::Util::instance()->server_cleanup();
  return 0;
}
