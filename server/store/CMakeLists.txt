# rapid_store: the daemon's persistence (tracks, races, race logs) in one SQLite file. Stores
# strings: no solver, JSON, HTTP or logging dependency.
find_package(SQLite3 REQUIRED)

add_library(rapid_store src/store.cpp src/journal.cpp)
add_library(rapid::store ALIAS rapid_store)
target_include_directories(rapid_store PUBLIC include)
target_link_libraries(rapid_store PRIVATE SQLite::SQLite3 Threads::Threads)
target_compile_options(rapid_store PRIVATE -Wall -Wextra)
