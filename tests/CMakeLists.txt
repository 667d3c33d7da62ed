find_package(doctest REQUIRED)

# One executable per tests/test_*.cpp, each a CTest test.
file(GLOB BBOXPRED_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${BBOXPRED_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE bboxpred_programs doctest::doctest)
  target_compile_definitions(${name} PRIVATE
    BBOXPRED_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    BBOXPRED_FIXTURE_DIR="${PROJECT_SOURCE_DIR}/tests/fixtures"
    BBOXPRED_LIVE_FIXTURE_DIR="${PROJECT_BINARY_DIR}/live_fixtures")
  add_test(NAME ${name} COMMAND ${name} WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
endforeach()
