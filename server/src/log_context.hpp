#pragma once
// Every log line about a request carries its id: the connection thread sets the id of the
// request it serves, and the log pattern's %* flag prints it ("-" outside a request).
#include <string>

namespace rapid::server {

void set_log_request_id(std::string id);  // "" when the request is done
// Installs the daemon's pattern (time, level, [req ID], message) on the default logger.
void install_log_pattern();

}  // namespace rapid::server
