/* xmlEscape: the text of SVG drawings, label sheets and Avahi's file, whatever it holds. */
#include <gtest/gtest.h>

#include "relicscan/common/xml_escape.h"

TEST(XmlEscape, EntitiesForMarkupAndSpacesForControlCharacters)
{
	using relicscan::xmlEscape;
	EXPECT_EQ(xmlEscape("rim 160 mm"), "rim 160 mm");
	EXPECT_EQ(xmlEscape("a<b>&\"c'"), "a&lt;b&gt;&amp;&quot;c&apos;");
	EXPECT_EQ(xmlEscape(std::string("x\ny\tz\x01\0", 7)), "x y z  ");
	EXPECT_EQ(xmlEscape("Ø 120 ± 1"), "Ø 120 ± 1"); // UTF-8 passes through
	EXPECT_EQ(xmlEscape(""), "");
}
