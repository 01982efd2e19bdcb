#pragma once
// The project's module namespaces, opened for test code (tests read like
// the modules they check; a name that two modules share is qualified).
namespace ghostflip::core {}
namespace ghostflip::grid {}
namespace ghostflip::particles {}
namespace ghostflip::decomposition {}
namespace ghostflip::solids {}
namespace ghostflip::stage {}
namespace ghostflip::scene {}
namespace ghostflip::transfer {}
namespace ghostflip::pressure {}
namespace ghostflip::flip {}
namespace ghostflip::sheets {}
namespace ghostflip::ghost_mass {}
namespace ghostflip::surface {}
namespace ghostflip::sim {}

using namespace ghostflip;
using namespace ghostflip::core;
using namespace ghostflip::grid;
using namespace ghostflip::particles;
using namespace ghostflip::decomposition;
using namespace ghostflip::solids;
using namespace ghostflip::stage;
using namespace ghostflip::scene;
using namespace ghostflip::transfer;
using namespace ghostflip::pressure;
using namespace ghostflip::flip;
using namespace ghostflip::sheets;
using namespace ghostflip::ghost_mass;
using namespace ghostflip::surface;
using namespace ghostflip::sim;
